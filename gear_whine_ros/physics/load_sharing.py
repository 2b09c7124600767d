"""Load sharing between the tooth pairs in contact (Pedrero; paper Section 2.3, eq. 10).

The approximate minimum-elastic-potential model of Pedrero et al. for transverse
contact ratios 1 < eps < 2, with xi the contact-point parameter of one pair measured
from the start of contact (docs/model.md, Load sharing):

* first double contact, xi in [0, eps - 1]:  R = 1/3 [1 + xi / (eps - 1)]   (1/3 -> 2/3)
* single contact,       xi in [eps - 1, 1]:  R = 1
* second double contact, xi in [1, eps]:      R = 1/3 [1 + (eps - xi) / (eps - 1)] (2/3 -> 1/3)

The functions are compiled with numba: the integration kernel calls zone_shares at
every evaluation; both also work on plain Python floats.
"""

from __future__ import annotations

from gear_whine_ros.core.jit import kernel_inline, kernel_jit


@kernel_jit
def load_share(xi: float, eps: float) -> float:
    """Share R(xi) of the total normal force carried by the pair at xi (0 outside contact).

    A pair is in contact for xi in [0, eps): at the instant one pair enters (xi = 0)
    the pair at xi = 1 carries 2/3 and the one reaching eps has left, as in
    geometry.pairs_in_contact, so the shares of the pairs in contact always sum to 1.
    """
    if xi < 0.0 or xi >= eps:
        return 0.0
    if xi < eps - 1.0:
        return (1.0 + xi / (eps - 1.0)) / 3.0
    if xi < 1.0:
        return 1.0
    return (1.0 + (eps - xi) / (eps - 1.0)) / 3.0


@kernel_inline
def zone_shares(xi_newest: float, eps: float, zone: int) -> tuple[float, float]:
    """Shares (R_newest, R_older) inside a frozen contact zone (0 double, 1 single).

    Within a zone the formulas are used as smooth extensions, so a stage point that
    lies a rounding error past the zone boundary does not switch branches: that is
    what lets the integrator converge at 4th order (the step is split at boundaries).
    """
    if zone == 0:
        r_new = (1.0 + xi_newest / (eps - 1.0)) / 3.0
        return r_new, 1.0 - r_new
    return 1.0, 0.0
