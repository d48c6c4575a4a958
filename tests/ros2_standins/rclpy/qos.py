qos_profile_sensor_data = "sensor_data"
