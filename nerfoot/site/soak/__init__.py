"""`nerfoot soak` on a real bundle: the simulated room, the gateway and a zenoh router as
processes of their own, faults injected on a seeded schedule, every stop judged at the
robot (docs/soak.md)."""
