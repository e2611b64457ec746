"""Real flight stacks for a user: ArduCopter SITL / PX4 SIH processes (:mod:`.stacks`), a fleet of them
kept flyable (:mod:`.fleet`, :mod:`.probe`) and the ring layout of the real-stack tests (:mod:`.ring`)."""
