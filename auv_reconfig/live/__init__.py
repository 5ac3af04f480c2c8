"""The live view: a Foxglove WebSocket server for the suite's topics (no rclpy here)."""
