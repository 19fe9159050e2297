"""led_depth: train and evaluate depth networks on ledsim / NSDD pattern and high-beam pairs."""
__version__ = "0.1.0"
