"""rclpy's calls the bridge makes; published messages are kept in `PUBLISHED` (topic, msg)."""

PUBLISHED = []
_state = {"ok": False}


def init():
    if _state["ok"]:
        raise RuntimeError("rclpy.init() called twice")
    _state["ok"] = True


def ok():
    return _state["ok"]


def shutdown():
    if not _state["ok"]:
        raise RuntimeError("rclpy.shutdown() before init()")
    _state["ok"] = False


class _Publisher:
    def __init__(self, msg_type, topic):
        self.msg_type, self.topic = msg_type, topic

    def publish(self, msg):
        if not isinstance(msg, self.msg_type):
            raise TypeError(f"expected {self.msg_type.__name__}, got {type(msg).__name__}")
        PUBLISHED.append((self.topic, msg))


class _Node:
    def __init__(self, name):
        self.name = name
        self.destroyed = False

    def create_publisher(self, msg_type, topic, qos):
        if self.destroyed or not _state["ok"]:
            raise RuntimeError("node is not usable")
        return _Publisher(msg_type, topic)

    def destroy_node(self):
        self.destroyed = True


def create_node(name):
    if not _state["ok"]:
        raise RuntimeError("rclpy.init() first")
    return _Node(name)
