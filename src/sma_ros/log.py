"""A ``log(level, message)`` for the ROS-free loops (``sma_core.daq``), on a node's logger."""


def leveled(logger):
    """``log(level, message)``, level ``info``, ``warn`` or ``error``, on ``logger``.

    rclpy ties one severity to each logging call site, so each severity has its own."""
    def log(level, message):
        if level == 'error':
            logger.error(message)
        elif level == 'warn':
            logger.warning(message)
        else:
            logger.info(message)
    return log
