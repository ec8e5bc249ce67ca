"""What changes with the vehicle set: hover, LLC margins and the shield's bounds per set.

For each named vehicle set (:data:`dynamics.params.VEHICLE_PRESETS`) at the default LLC and
the closed loop's 17 Hz tick (29 steps of 2 ms): the hover thrust and command, the largest
thrust per weight, the linear closed loop's poles and margins per channel
(:func:`dynamics.control_design.closed_loop_report`), the graded shield's bounds derived for
the closed-loop shield's rule (:func:`analysis.engine.shield_bounds.derive_bounds`) and those
shipped for the set (:data:`ephemeral.presets.VEHICLE_SHIELDS`), and whether the default's
bounds hold on it.

Run: ``python papers/scripts/vehicle_sets.py``
"""

from __future__ import annotations

from analysis.engine.shield_bounds import REFERENCE_DT, REFERENCE_SUBSTEPS, derive_bounds
from dynamics.control_design import closed_loop_report
from dynamics.params import VEHICLE_PRESETS, LLCParams
from ephemeral.presets import CLOSED_LOOP_SHIELD, VEHICLE_SHIELDS


def main() -> None:
    llc, s = LLCParams(), CLOSED_LOOP_SHIELD
    tick = REFERENCE_SUBSTEPS * REFERENCE_DT
    assert s.caps is not None and s.stop_lengths is not None
    for name, p in VEHICLE_PRESETS.items():
        print(f"== {name}: mass {p.mass} kg, cmd_f_coef {p.cmd_f_coef}, tau {p.thrust_tau} s")
        print(f"  hover thrust {p.hover_thrust:.4f} N, hover command {p.hover_command:.4f} N, "
              f"max thrust {p.max_thrust:.4f} N (x{p.max_thrust / p.hover_thrust:.3f} weight)")
        for axis in ("x", "z"):
            r = closed_loop_report(p, llc, axis)
            poles = ", ".join(f"{z.real:.2f}{z.imag:+.2f}j" for z in r.poles)
            print(f"  {axis}: poles {poles}; rise {r.rise_time:.3f} s, settle "
                  f"{r.settling_time:.3f} s, overshoot {r.overshoot:.2f} %; GM x"
                  f"{r.gain_margin:.2f} / x{r.gain_margin_low:.3f}, PM {r.phase_margin:.1f} deg "
                  f"at {r.crossover:.2f} rad/s; velocity loop GM {r.inner_gain_margin:.2f}, "
                  f"PM {r.inner_phase_margin:.1f} deg")
        b = derive_bounds(p, llc, tuple(s.caps), s.memory, s.reset_on_stop, s.escape_wait,
                          tick, REFERENCE_DT)  # fmt: skip
        shipped = VEHICLE_SHIELDS[name]
        print(f"  derived: L_1..L_n {b.stop_lengths}, L_0 {b.rest_length}, R {b.escape_rest}, "
              f"g {b.escape_gain}")
        print(f"  shipped: L_1..L_n {shipped.stop_lengths}, L_0 {shipped.rest_length}, "
              f"R {shipped.escape_rest}, g {shipped.escape_gain}")
        holds = (all(a >= w for a, w in zip(s.stop_lengths, b.stop_lengths, strict=True))
                 and (s.rest_length or 0.0) >= b.rest_length
                 and (s.escape_rest or 0.0) >= (b.escape_rest or 0.0)
                 and (s.escape_gain or 0.0) >= (b.escape_gain or 0.0))  # fmt: skip
        print(f"  the default's bounds hold on it: {holds}")


if __name__ == "__main__":
    main()
