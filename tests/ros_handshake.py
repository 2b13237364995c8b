"""Make sure a service's answers reach this process before a test relies on the first one."""
import time


def handshake(node, client, request, timeout_s: float = 60.0, resend_after_s: float = 5.0) -> None:
    """Send ``request`` (a cheap one: the service may refuse it) until an answer arrives.

    ``wait_for_service()`` only knows that the service's request reader matched this client. Fast DDS drops
    a response whose reader the service has not matched within 100 ms (ros2/rmw_fastrtps#390), which a
    loaded machine can hit on the very first call, and the test then waits for an answer that never comes.
    The answer's content is not checked here: the tests do that.
    """
    import rclpy
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        future = client.call_async(request)
        rclpy.spin_until_future_complete(node, future, timeout_sec=resend_after_s)
        if future.done():
            return
        client.remove_pending_request(future)
    raise AssertionError(f'{client.srv_name} did not answer within {timeout_s:.0f} s of appearing')
