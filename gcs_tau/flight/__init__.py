"""Flying a verified plan over MAVLink: the flight's phases (:mod:`.flight`, :mod:`.phases`), its clocks,
checks, monitor and setpoint streams, the fleet file, and the flight log it leaves (:mod:`.log`, :mod:`.summary`)."""
