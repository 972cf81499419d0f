"""What the interop scripts share."""
import socket


def free_port():
    """A UDP port on 127.0.0.1 nobody is bound to now."""
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port
