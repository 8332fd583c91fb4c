//! Opt-in live adaptation of the weight prior to the person wearing the shoes
//! (`gaitcast serve --adapt`).
//!
//! After each completed step with the shoes on, the leg's [`PriorAdapter`] fits the step's
//! measured forces on the model's basis and updates the prior by the exponentially weighted
//! recursion of `gaitcast_method::adapt` (Finch 2009, sections 4-5: `mu += alpha d`,
//! `Sigma <- (1 - alpha)(Sigma + alpha d d^T)`, `d = w - mu`, `w` of length
//! `D x B` = observed then controlled DOFs times bases); the live estimator takes the new
//! prior through [`Estimator::adapt_prior`]. Forces are the tared shoe counts of the wire
//! frame (the units the model predicts); a frame without shoe data is buffered with NaN
//! forces, and a step with fewer than `MIN_STEP_SAMPLES` measured samples per channel, or one
//! not covering every tenth of the cycle, is not used. IMU gap frames are not buffered.
//! Single models only: a model library's experts keep their own priors.

use gaitcast_library::AnyModel;
use gaitcast_method::adapt::{AdaptConfig, PriorAdapter};
use gaitcast_method::{Estimator, StepEstimate};

/// The live setting: the training prior counts as 10 steps, forgetting floor 0.05 (a memory
/// of about 20 steps), covariance updated. This is what the grouped inner cross-validation of
/// `gaitcast eval --adapt` (training recordings only, 5-step protocol) chose on the largest
/// training set it was run on (walking-pipino's "new people" split: every development
/// recording but those of its 6 test subjects), without standing calibration, and within one
/// person; with standing calibration the same selection chose `prior_steps=3` on that set
/// (docs/results-walking-pipino.md, "Adaptation"). It was not chosen by a test score.
pub const LIVE_ADAPT: AdaptConfig = AdaptConfig {
    prior_steps: 10.0,
    min_alpha: 0.05,
    adapt_cov: true,
};

/// One leg's prior adapter and its buffer of the frame's forces in model order.
pub struct LiveAdapter {
    adapter: PriorAdapter,
    measured: Vec<f64>,
}

impl LiveAdapter {
    /// The adapter of a single model whose live estimator can adapt; `None` for a model
    /// library or an estimator without [`Estimator::adapt_prior`].
    pub fn for_leg(
        model: &AnyModel,
        estimator: &mut dyn Estimator,
        cfg: AdaptConfig,
    ) -> Option<LiveAdapter> {
        let AnyModel::Single(m) = model else {
            return None;
        };
        // handing the estimator its own prior changes nothing and says whether it can adapt
        estimator.adapt_prior(&m.prior).then(|| LiveAdapter {
            adapter: PriorAdapter::new(m, cfg),
            measured: Vec::with_capacity(m.controlled_names.len()),
        })
    }

    /// After `estimator` stepped on `observed` (model order) and gave `est`: buffers the
    /// frame with its measured forces (`force_counts` in wire slots; `slots[c]` is the slot
    /// of controlled channel `c`) and, when the frame completed a usable step, hands the
    /// adapted prior to the estimator. Returns whether the prior changed.
    pub fn after_step(
        &mut self,
        estimator: &mut dyn Estimator,
        est: &StepEstimate,
        observed: &[f64],
        force_counts: &[Option<f64>; 4],
        slots: &[Option<usize>],
    ) -> bool {
        self.measured.clear();
        self.measured.extend(slots.iter().map(|s| {
            s.and_then(|i| force_counts.get(i).copied().flatten())
                .unwrap_or(f64::NAN)
        }));
        match self.adapter.push(est.phase, observed, &self.measured) {
            Some(prior) => estimator.adapt_prior(prior),
            None => false,
        }
    }

    /// Steps that have updated the prior.
    pub fn steps_used(&self) -> usize {
        self.adapter.steps_used()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::live_model::{controlled_slots, LiveLeg};
    use crate::source::ImuInput;
    use gaitcast_wire::LegFrame;

    /// A person whose forces are 1.3x the training walker's: the adaptive leg learns the
    /// scale from the steps it has seen and predicts the later steps closer than the plain
    /// leg; a model library gets no adapter.
    #[test]
    fn the_live_prior_adapts_after_completed_steps_with_shoes_on() {
        let trials = crate::devices_source::emulated_trials(0.5, 5).expect("emulated trials");
        let model = gaitcast_method::train(&trials, &gaitcast_method::TrainConfig::default())
            .expect("train");
        let any = AnyModel::Single(Box::new(model.clone()));
        let [mut plain, _] = LiveLeg::pair(&any, 100.0).expect("plain legs");
        let [mut adaptive, _] =
            LiveLeg::pair_adaptive(&any, 100.0, Some(LIVE_ADAPT)).expect("adaptive legs");
        assert_eq!(plain.adaptation_steps(), None);
        let person = gaitcast_method::Trial {
            controlled: trials[1]
                .controlled
                .iter()
                .map(|c| gaitcast_method::Channel {
                    name: c.name.clone(),
                    values: c.values.iter().map(|v| 1.3 * v).collect(),
                })
                .collect(),
            ..trials[1].clone()
        };
        let slots = controlled_slots(any.controlled_names());
        let n = person.len();
        let (mut err_plain, mut err_adapt, mut scored) = (0.0, 0.0, 0usize);
        let mut last_frames = (LegFrame::default(), LegFrame::default());
        for k in 0..n {
            let imu = ImuInput {
                angle_deg: person.observed[0].values[k],
                sag_gyro_dps: person.observed[1].values[k],
                ..Default::default()
            };
            let mut forces = [None; 4];
            for (c, s) in slots.iter().enumerate() {
                if let Some(s) = s {
                    forces[*s] = Some(person.controlled[c].values[k]).filter(|v| v.is_finite());
                }
            }
            let (mut fp, mut fa) = (LegFrame::default(), LegFrame::default());
            fp.force_counts = forces;
            fa.force_counts = forces;
            plain.step(Some(&imu), &mut fp);
            adaptive.step(Some(&imu), &mut fa);
            last_frames = (fp.clone(), fa.clone());
            if k < n / 2 {
                continue;
            }
            for (s, f) in forces.iter().enumerate() {
                if let (Some(f), Some(p), Some(a)) = (f, fp.predicted_now[s], fa.predicted_now[s]) {
                    err_plain += (p.mean - f).powi(2);
                    err_adapt += (a.mean - f).powi(2);
                    scored += 1;
                }
            }
        }
        let used = adaptive.adaptation_steps().expect("an adaptive leg");
        println!(
            "{used} steps adapted; second half RMSE plain {:.1} adaptive {:.1} counts ({scored} values)",
            (err_plain / scored as f64).sqrt(),
            (err_adapt / scored as f64).sqrt()
        );
        assert!(used >= 5, "only {used} steps updated the prior");
        assert_eq!(
            last_frames.0.prior_steps_learned, None,
            "the plain leg does not adapt"
        );
        assert_eq!(
            last_frames.1.prior_steps_learned,
            Some(used as u32),
            "the wire frame carries the steps learned"
        );
        assert!(scored > n, "scored {scored} values");
        assert!(
            err_adapt < 0.7 * err_plain,
            "adaptive {err_adapt} vs plain {err_plain} (squared errors)"
        );
        let lib = gaitcast_library::ModelLibrary::from_experts(
            vec![gaitcast_library::Expert {
                condition: "level".into(),
                model,
            }],
            gaitcast_library::SelectorConfig::default(),
        )
        .expect("library");
        let lib = AnyModel::Library(Box::new(lib));
        let [leg, _] = LiveLeg::pair_adaptive(&lib, 100.0, Some(LIVE_ADAPT)).expect("library legs");
        assert_eq!(leg.adaptation_steps(), None, "libraries are not adapted");
    }
}
