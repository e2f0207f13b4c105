"""The rigid level, ``tether.model = "rigid"`` (massive pieces) or ``"rigid_massless"``: straight
inextensible pieces between consecutive bodies (main satellite, climbers, sub satellite), each
piece's length prescribed by the climbers' paths and its tension the multiplier of that length
constraint (:mod:`.problem`), run by the same time loop, stepper, hooks and files as the elastic
level (:mod:`.simulation`).  One climber is the classical two-piece dumbbell (paper Sec. III.A)."""
from .simulation import RigidSimulation

__all__ = ["RigidSimulation"]
