"""System identification from sea trials (thesis §4.1, §4.4, §6.1), and calibration from
ordinary station keeping.

The package: :mod:`.parameters` (the typed parameters both fits share, and how a fitted
vessel is built and given its standard errors), :mod:`.weather` (the weather both fit
alongside), :mod:`.trials`, :mod:`.fit` (identify), :mod:`.arx`, :mod:`.calibrate`.

* :func:`trials_program`: the manoeuvres of thesis §4.1 and §6.1 (accelerate ahead and hold a
  speed, astern, sideways with one drive reversed, zero throttle in gear ahead and astern, turns)
  plus a programmed routine of random input steps (§6.2) for the ARX model; as a checklist a
  crew can follow and as an open-loop scenario for the simulator.
* :func:`identify`: the default is a joint nonlinear least-squares fit of the open-loop
  simulation (the Rust core's ``trial_response``) to all trial segments at once, with the
  weather estimated alongside so that trials in moderate weather still give unbiased
  parameters: one current and one wind for the session (acting through the vessel's own
  damping and windage, so their forces turn with the boat) and one constant force (waves,
  felt through the hull's ``wave_drift_abeam_ratio``).
  A free constant force *per segment*, as first planned, cannot work: within a segment at one
  heading it is indistinguishable from a body-fixed thrust error (notes.md, identifiability),
  and the fit used it to bend the thrust gain by 20 %. ``method="stepwise"`` is the
  thesis' procedure (gain and idle thrust from steady runs with the base damping, the reverse
  factor from eq. 4.3, the masses from eq. 4.6-4.9). Every parameter carries a standard error
  from the Jacobian; the fit an NRMSE per segment and signal.
* :func:`calibrate`: the thrust map of each drive from a heading sweep while holding station
  (no trials), regularised toward the vessel by its uncertainty.
* :func:`fit_arx`: the 2×2 MIMO ARX model (thesis eq. 4.14) from the programmed-routine steps,
  its order chosen on validation segments, written in the file format the ``arx`` estimator
  reads.

Motion alone determines forces only relative to inertia (scaling M, D and every thrust by the
same factor leaves the motion unchanged), so one absolute quantity must be known: the surge
inertia ``M11 = mass_kg + added_mass_surge_kg`` of the base vessel, from the boat's weight. The
direction of the weather, which is what windward needs, does not depend on that scale.
"""

from windward.identify.arx import ArxFit, arx_predict, arx_regress, fit_arx
from windward.identify.calibrate import CalibrationError, CalibrationResult, calibrate
from windward.identify.fit import IdentificationResult, SegmentFit, identify
from windward.identify.parameters import (
                                          IdentificationError,
                                          Parameter,
                                          damping_forces,
                                          parameter,
                                          vessel_parameters,
                                          with_uncertainty,
                                          with_values,
)
from windward.identify.trials import (
    Manoeuvre,
    TrialsProgram,
    segments_from,
    simulate_trials,
    trials_program,
)

__all__ = ["ArxFit", "CalibrationError", "CalibrationResult", "IdentificationError",
           "IdentificationResult", "Manoeuvre", "Parameter", "SegmentFit", "TrialsProgram",
           "arx_predict", "arx_regress", "calibrate", "damping_forces", "fit_arx", "identify",
           "parameter", "segments_from", "simulate_trials", "trials_program",
           "vessel_parameters",
           "with_uncertainty", "with_values"]
