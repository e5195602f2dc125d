"""The one probe of pymunk's private cffi binding to Chipmunk (``pymunk._chipmunk_cffi``).

drivesim calls Chipmunk directly where pymunk's property wrappers cost most: the car's
physics sub-step (:mod:`drivesim.car`), the ray casts and the clearance query
(:mod:`drivesim.sensors`), and building thousands of static wall shapes
(:mod:`drivesim.world`: the walls are bare Chipmunk shapes, in the physics space too). About 3x
cheaper there; the results are the same numbers.

The binding is private, so it is probed once, here, for every function drivesim calls. If it
is missing or lacks one of them, ``AVAILABLE`` is False and every caller takes pymunk's
public API instead (``ffi`` and ``lib`` are then None).
"""

from __future__ import annotations

__all__ = ["AVAILABLE", "BATCH_AVAILABLE", "ffi", "lib", "FUNCTIONS", "BATCH_FUNCTIONS"]

#: every Chipmunk function drivesim calls through the binding
FUNCTIONS = (
    # drivesim.car
    "cpBodyGetAngle", "cpBodyGetVelocity", "cpBodySetVelocity", "cpBodyGetAngularVelocity",
    "cpBodySetAngularVelocity", "cpBodyGetPosition", "cpSpaceStep",
    # drivesim.sensors
    "cpSpaceSegmentQueryFirst", "cpSpacePointQueryNearest",
    # drivesim.world
    "cpShapeSetFriction", "cpShapeSetElasticity", "cpShapeSetCollisionType", "cpShapeSetFilter",
    "cpSegmentShapeNew", "cpPolyShapeNewRaw", "cpSpaceAddShape", "cpSpaceRemoveShape", "cpShapeFree",
    "cpShapeGetSpace", "cpShapeGetFilter", "cpShapeSetUserData",
)

#: pymunk's batch API entry points (:mod:`drivesim.fleet` reads and writes every body in one call)
BATCH_FUNCTIONS = ("cpSpaceEachBody", "pmSpaceBodyGetIteratorFuncBatched", "pmSpaceBodySetIteratorFuncBatched",
                   "pmFloatArrayNew", "pmIntArrayNew", "cpShapeGetFilter")

try:
    from pymunk._chipmunk_cffi import ffi, lib

    AVAILABLE = all(hasattr(lib, name) for name in FUNCTIONS)
    BATCH_AVAILABLE = AVAILABLE and all(hasattr(lib, name) for name in BATCH_FUNCTIONS)
except Exception:  # pragma: no cover (a pymunk without the binding)
    ffi = lib = None
    AVAILABLE = BATCH_AVAILABLE = False

if not AVAILABLE:  # pragma: no cover
    ffi = lib = None
    BATCH_AVAILABLE = False
