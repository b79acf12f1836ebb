//! Open-loop response of a candidate model to recorded trials, for identification.
//!
//! Each trial segment starts from the measured velocity and heading at its first sample and
//! is simulated open loop with the logged helm signals (thesis eq. 4.7: "a simulated system
//! where the input to the real system has been used to actuate an open loop simulation"):
//! ```text
//! M nu_dot + C_RB(nu) nu + d(nu - nu_c) = tau + [K R(psi)^T F_seg,NE ; N_seg],   psi_dot = r
//! ```
//! with a current nu_c and a wind (one each for the session: through the vessel's own damping
//! and windage, so their forces turn with the boat) and a constant disturbance force per
//! segment (felt as the waves' drift is: `K = diag(1, k)` before R(psi)^T F, k the vessel's
//! `wave_drift_abeam_ratio`), so that trials run in weather still give unbiased parameters.
//! tau comes from the estimators' thruster model ([`crate::estimators::ActuatorModel`]); the
//! force over each interval is the one at its start.
use crate::estimators::{time_step, ActuatorModel, ActuatorState, Sample};
use crate::model::{to_body, Model};

/// Air density the identification's wind force uses, kg/m^3.
pub const AIR_DENSITY_KGPM3: f64 = 1.224;

/// The weather of a trial session: one current and one wind (N, E, m/s; the wind as the air's
/// velocity) and a constant [F_N, F_E, N] per segment.
#[derive(Debug, Clone, Copy)]
pub struct TrialWeather<'a> {
    pub current_ne_mps: [f64; 2],
    pub wind_ne_mps: [f64; 2],
    pub forces: &'a [[f64; 3]],
}

/// Predicted [u, v, r] at every sample (NaN outside segments and before a segment's start).
///
/// `segment[k]` is the segment index of sample k (negative: not part of any segment);
/// `forces[s]` the constant [F_N, F_E, N] of segment s.
pub fn trial_response(
    model: &Model,
    actuators: &ActuatorModel,
    samples: &[Sample],
    segment: &[i64],
    weather: &TrialWeather,
    out: &mut [[f64; 3]],
) {
    let (current_ne_mps, wind_ne_mps, forces) =
        (weather.current_ne_mps, weather.wind_ne_mps, weather.forces);
    let mut active: i64 = -1;
    let mut nu = [0.0; 3];
    let mut psi = 0.0;
    // the thrust lag runs through every sample, across segment boundaries: a segment
    // starts with the thrust the drives really have, not with the new command
    let mut act = ActuatorState::default();
    let mut act_time = f64::NAN;
    let mut tau_prev = [0.0; 3];
    let mut prev_t = f64::NAN;
    for (k, s) in samples.iter().enumerate() {
        out[k] = [f64::NAN; 3];
        // force over the interval ending at this sample: the one at its start
        let tau = tau_prev;
        if let Some((a, t)) = actuators.tau(&act, s, time_step(act_time, s.time_s)) {
            act = a;
            act_time = s.time_s;
            tau_prev = t;
        }
        let seg = segment[k];
        if seg < 0 || seg as usize >= forces.len() {
            active = -1;
            continue;
        }
        if seg != active {
            // a new segment: start from the measured state once it is complete
            if !(s.u_mps.is_finite()
                && s.v_mps.is_finite()
                && s.heading_rad.is_finite()
                && act.started)
            {
                continue;
            }
            active = seg;
            nu = [
                s.u_mps,
                s.v_mps,
                if s.r_radps.is_finite() {
                    s.r_radps
                } else {
                    0.0
                },
            ];
            psi = s.heading_rad;
            prev_t = s.time_s;
            out[k] = nu;
            continue;
        }
        let dt = time_step(prev_t, s.time_s);
        let f = forces[seg as usize];
        let n = crate::estimators::substeps(dt, 0.1);
        let h = dt / n as f64;
        for _ in 0..n {
            let deriv = |nu: &[f64; 3], psi: f64| -> ([f64; 3], f64) {
                let (sp, cp) = psi.sin_cos();
                let (uc, vc) = to_body(cp, sp, current_ne_mps[0], current_ne_mps[1]);
                // the constant force as the waves' drift acts (Model::wave_drift_body)
                let (fx, fy) = model.wave_drift_body(cp, sp, f[0], f[1]);
                let (uw, vw) = to_body(cp, sp, wind_ne_mps[0], wind_ne_mps[1]);
                let w = model.wind_force(nu[0] - uw, nu[1] - vw, AIR_DENSITY_KGPM3);
                let total = [tau[0] + fx + w[0], tau[1] + fy + w[1], tau[2] + f[2] + w[2]];
                (model.nu_dot(nu, &total, uc, vc), nu[2])
            };
            let (k1, p1) = deriv(&nu, psi);
            let n2 = [
                nu[0] + 0.5 * h * k1[0],
                nu[1] + 0.5 * h * k1[1],
                nu[2] + 0.5 * h * k1[2],
            ];
            let (k2, p2) = deriv(&n2, psi + 0.5 * h * p1);
            let n3 = [
                nu[0] + 0.5 * h * k2[0],
                nu[1] + 0.5 * h * k2[1],
                nu[2] + 0.5 * h * k2[2],
            ];
            let (k3, p3) = deriv(&n3, psi + 0.5 * h * p2);
            let n4 = [nu[0] + h * k3[0], nu[1] + h * k3[1], nu[2] + h * k3[2]];
            let (k4, p4) = deriv(&n4, psi + h * p3);
            for i in 0..3 {
                nu[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
            }
            psi += h / 6.0 * (p1 + 2.0 * p2 + 2.0 * p3 + p4);
        }
        if dt > 0.0 {
            prev_t = s.time_s;
        }
        out[k] = nu;
    }
}
