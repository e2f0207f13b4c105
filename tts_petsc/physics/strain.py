r"""Strain laws: one class each, in the registry :data:`LAWS` (a scene's ``tether.strain``).

A law is a measure eps(lambda) of the element's stretch lambda = |d| / l (d = X_b - X_a, l = p_b - p_a
its material, unstretched, length); every law's strain energy is the same function of its eps,

    E_s = E A l max(eps, 0)^2 / 2        (J; tension only: a slack element, |d| <= l, carries none)

and its tension is T = dE_s/d|d| = E A eps deps/dlambda (N).  The law's integer ``code`` is its
branch of the compiled elastic term and damping (:mod:`tts_petsc.physics.kernels.element`).

* ``green`` (the paper's, Eq. 18): eps = (lambda^2 - 1) / 2, T = E A eps lambda.
* ``engineering`` (the mooring codes' law, MoorDyn, OrcaFlex): eps = lambda - 1, T = E A eps.

The two agree to first order in eps; at the same stretch the Green tension is larger by
E A eps^2 (3/2 + eps/2), a relative 1.5 eps.  The Kelvin-Voigt damping (``tether.damping`` eta)
is the Rayleigh function D = eta E A l epsdot^2 / 2 of the law's own strain rate, with or without
tension, so it adds eta E A epsdot to the tension of either law.
"""
from __future__ import annotations

from .registry import Registry


class StrainLaw:
    """Base of the laws: a name and the code of its compiled branch."""
    name = None
    code = None


class GreenStrain(StrainLaw):
    """eps = (|d|^2 - l^2) / (2 l^2) (Eq. 18)."""
    name = "green"
    code = 0


class EngineeringStrain(StrainLaw):
    """eps = |d| / l - 1."""
    name = "engineering"
    code = 1


#: The strain laws a scene may name (``tether.strain``); the scene loader accepts these only.
LAWS = Registry("strain law", "tether.strain", "laws")
register = LAWS.register
law_for = LAWS.named

for _law in (GreenStrain, EngineeringStrain):
    register(_law)
