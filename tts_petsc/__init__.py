"""tts-petsc: NPFEM-ALE simulation of tether transportation systems with PETSc.

Public API: :func:`load_scene`, :func:`simulate`, :class:`Result`, :class:`SceneError`.
"""
__version__ = "0.1.0"


def __getattr__(name):
    # Lazy imports: loading a scene must not initialise PETSc.
    if name in ("load_scene", "SceneError", "scene_from_dict"):
        from . import scene
        return getattr(scene, name)
    if name in ("simulate", "Result", "SolverError", "Simulation"):
        from . import driver
        return getattr(driver, name)
    raise AttributeError(name)
