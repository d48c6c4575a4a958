"""A message made empty, as rclpy makes them: nested messages exist before they are set."""


class Message:
    def __getattr__(self, name):
        if name.startswith("_"):
            raise AttributeError(name)
        value = Message()
        object.__setattr__(self, name, value)
        return value


def message_types(module_globals, *names):
    for name in names:
        module_globals[name] = type(name, (Message,), {})
