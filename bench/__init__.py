"""rtht-bench: a virtual bench for real-time hybrid testing of multibody systems."""
