from _message import message_types

message_types(globals(), "PoseStamped", "PoseWithCovarianceStamped")
