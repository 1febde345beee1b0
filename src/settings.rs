//! The parameters a user changes while previewing: every slider of the previewer, as one
//! value that can be compared, clamped, saved with a snapshot and applied to a base scene.
//!
//! A [`Settings`] starts from the scene file's values; [`Settings::apply`] gives the scene to
//! render. Which changes invalidate the accumulated image is decided here, in one place
//! ([`Settings::restart_needed`]), so the previewer and any other driver agree.

use crate::material::Spread;
use crate::ranges::Count;
use crate::sampling::{Effect, SamplerKind};
use crate::scene::{RenderSettings, Scene};
use serde::{Deserialize, Serialize};

/// Resolution scales offered for quick exploration.
pub const RESOLUTION_SCALES: [f32; 3] = [0.25, 0.5, 1.0];
pub use crate::ranges::{Bound, MAX_EXPOSURE_STOPS, MAX_MULTIPLIER};

/// Everything the previewer's controls set.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Settings {
    /// Target samples per pixel.
    pub samples: u32,
    /// Sample pattern, by scene-file name.
    pub sampler: String,
    /// Random seed.
    pub seed: u64,
    /// Reflection recursion limit.
    pub max_depth: u32,
    /// Fraction of the scene's resolution to render at, one of [`RESOLUTION_SCALES`].
    pub resolution_scale: f32,
    /// Display exposure in stops (tone mapping only: never restarts a render).
    pub exposure_stops: f32,
    /// Reflection spread of each material, radians, in the scene's material order.
    pub spreads: Vec<f32>,
    /// Multiplier on every spread.
    pub spread_scale: f32,
    /// Radius of each light, scene units, in the scene's light order.
    pub light_radii: Vec<f32>,
    /// Multiplier on every light radius.
    pub radius_scale: f32,
    /// Lens radius, scene units (0 = pinhole).
    pub aperture: f32,
    /// Distance to the plane in focus, scene units.
    pub focus_distance: f32,
    /// How long the shutter stays open from the scene's opening time.
    pub shutter_length: f32,
    /// Stop once the estimated relative error is at most this many percent, besides the
    /// sample target; 0 = render to the target. (Absent from older snapshots.)
    #[serde(default)]
    pub error_goal_percent: f32,
    /// Which effect's noise to render alone (`pixel`, `lens`, `time`, `light`,
    /// `reflection`, `transmission`), every other one frozen; `all` renders normally.
    #[serde(default = "all_effects")]
    pub noise_from: String,
    /// Adaptive sampling ([`crate::adaptive`]): after the first passes, each pixel renders
    /// in a share of the passes that follows its noise. (Absent from older snapshots.)
    #[serde(default)]
    pub adaptive: bool,
    /// Whether the passes split into independent halves that estimate the error (the
    /// default); off, they follow one pattern of the whole target: less error at edges,
    /// no estimate, so neither adaptive sampling nor an error goal. (Absent from older
    /// snapshots: on.)
    #[serde(default = "on")]
    pub error_estimate: bool,
}

fn on() -> bool {
    true
}

/// The [`Settings::noise_from`] that renders every effect.
pub const ALL_EFFECTS: &str = "all";

fn all_effects() -> String {
    ALL_EFFECTS.to_string()
}

impl Settings {
    /// The settings a scene file describes.
    pub fn from_scene(scene: &Scene) -> Self {
        let s = &scene.settings;
        Self {
            samples: s.samples,
            sampler: s.sampler.name().to_string(),
            seed: s.seed,
            max_depth: s.max_depth,
            resolution_scale: 1.0,
            exposure_stops: 0.0,
            spreads: scene.materials.iter().map(|m| m.spread.angle()).collect(),
            spread_scale: 1.0,
            light_radii: scene.lights.iter().map(|l| l.radius).collect(),
            radius_scale: 1.0,
            aperture: scene.camera.aperture,
            focus_distance: scene.camera.focus_distance,
            shutter_length: scene.camera.shutter[1] - scene.camera.shutter[0],
            error_goal_percent: 0.0,
            noise_from: all_effects(),
            adaptive: s.adaptive,
            error_estimate: s.error_estimate,
        }
    }

    /// A copy with every value forced into its valid range (NaN to the default) and the
    /// per-material and per-light lists fitted to `scene`, so no combination can break a
    /// render.
    pub fn clamped(&self, scene: &Scene) -> Self {
        let base = Self::from_scene(scene);
        let fit_list = |user: &[f32], base: &[f32], bound: Bound| -> Vec<f32> {
            base.iter()
                .enumerate()
                .map(|(i, &b)| bound.clamp(user.get(i).copied().unwrap_or(b), b))
                .collect()
        };
        let scale = RESOLUTION_SCALES
            .iter()
            .copied()
            .min_by(|a, b| {
                (a - self.resolution_scale)
                    .abs()
                    .total_cmp(&(b - self.resolution_scale).abs())
            })
            .unwrap_or(1.0);
        Self {
            samples: self.samples.clamp(Count::SAMPLES.min, Count::SAMPLES.max),
            sampler: SamplerKind::from_name(&self.sampler)
                .map_or(base.sampler, |k| k.name().to_string()),
            seed: self.seed,
            max_depth: self.max_depth.min(Count::DEPTH.max),
            resolution_scale: if self.resolution_scale.is_nan() {
                1.0
            } else {
                scale
            },
            exposure_stops: Bound::EXPOSURE.clamp(self.exposure_stops, 0.0),
            spreads: fit_list(&self.spreads, &base.spreads, Bound::SPREAD),
            spread_scale: Bound::MULTIPLIER.clamp(self.spread_scale, 1.0),
            light_radii: fit_list(&self.light_radii, &base.light_radii, Bound::LENGTH),
            radius_scale: Bound::MULTIPLIER.clamp(self.radius_scale, 1.0),
            aperture: Bound::LENGTH.clamp(self.aperture, base.aperture),
            focus_distance: Bound::FOCUS.clamp(self.focus_distance, base.focus_distance),
            shutter_length: Bound::LENGTH.clamp(self.shutter_length, base.shutter_length),
            // Both read the estimate: without one, they are off.
            error_goal_percent: match self.error_estimate {
                true => Bound::ERROR_GOAL.clamp(self.error_goal_percent, 0.0),
                false => 0.0,
            },
            noise_from: if Effect::from_name(&self.noise_from).is_some() {
                self.noise_from.clone()
            } else {
                all_effects()
            },
            adaptive: self.adaptive && self.error_estimate,
            error_estimate: self.error_estimate,
        }
    }

    /// These settings if every value is within the bounds the scene file obeys and fits
    /// `scene` (one spread per material, one radius per light), else the first value
    /// that is not, by name. For settings read from a file, where clamping would render
    /// something other than what the file says.
    pub fn checked(&self, scene: &Scene) -> Result<Self, String> {
        let (materials, lights) = (scene.materials.len(), scene.lights.len());
        if self.spreads.len() != materials || self.light_radii.len() != lights {
            return Err(format!(
                "the settings are for {} material(s) and {} light(s); the scene has {materials} and {lights}",
                self.spreads.len(),
                self.light_radii.len()
            ));
        }
        let (samples, depth) = (Count::SAMPLES, Count::DEPTH);
        if !(samples.min..=samples.max).contains(&self.samples) {
            return Err(format!(
                "samples: must be in [{}, {}], got {}",
                samples.min, samples.max, self.samples
            ));
        }
        if self.max_depth > depth.max {
            return Err(format!(
                "max_depth: must be in [0, {}], got {}",
                depth.max, self.max_depth
            ));
        }
        if SamplerKind::from_name(&self.sampler).is_none() {
            return Err(format!("sampler: unknown sampler `{}`", self.sampler));
        }
        if !RESOLUTION_SCALES.contains(&self.resolution_scale) {
            return Err(format!(
                "resolution_scale: must be one of {RESOLUTION_SCALES:?}, got {}",
                self.resolution_scale
            ));
        }
        Bound::EXPOSURE.check(self.exposure_stops, "exposure_stops")?;
        for (i, &v) in self.spreads.iter().enumerate() {
            Bound::SPREAD.check(v, &format!("spreads[{i}]"))?;
        }
        for (i, &v) in self.light_radii.iter().enumerate() {
            Bound::LENGTH.check(v, &format!("light_radii[{i}]"))?;
        }
        Bound::MULTIPLIER.check(self.spread_scale, "spread_scale")?;
        Bound::MULTIPLIER.check(self.radius_scale, "radius_scale")?;
        Bound::LENGTH.check(self.aperture, "aperture")?;
        Bound::FOCUS.check(self.focus_distance, "focus_distance")?;
        Bound::LENGTH.check(self.shutter_length, "shutter_length")?;
        Bound::ERROR_GOAL.check(self.error_goal_percent, "error_goal_percent")?;
        if !self.error_estimate && (self.adaptive || self.error_goal_percent > 0.0) {
            return Err(format!(
                "error_estimate: false leaves nothing to read for {}",
                if self.adaptive {
                    "adaptive sampling (adaptive: true)"
                } else {
                    "the error goal (error_goal_percent)"
                }
            ));
        }
        if self.noise_from != ALL_EFFECTS && Effect::from_name(&self.noise_from).is_none() {
            let names: Vec<&str> = Effect::ALL.iter().map(|(_, n)| *n).collect();
            return Err(format!(
                "noise_from: unknown effect `{}`; known: all, {}",
                self.noise_from,
                names.join(", ")
            ));
        }
        Ok(self.clone())
    }

    /// Each setting whose value differs in `other`, as `name value` with this one's value
    /// (display only values included).
    pub fn differences(&self, other: &Settings) -> Vec<String> {
        let (a, b) = (serde_json::json!(self), serde_json::json!(other));
        let Some(fields) = a.as_object() else {
            return Vec::new();
        };
        fields
            .iter()
            .filter(|(k, v)| b.get(k.as_str()) != Some(*v))
            .map(|(k, v)| format!("{k} {}", shown(v)))
            .collect()
    }

    /// The error goal as a fraction, if one is set.
    pub fn error_goal(&self) -> Option<f64> {
        (self.error_goal_percent > 0.0).then(|| self.error_goal_percent as f64 / 100.0)
    }

    /// The exposure as a linear factor, `2^stops`.
    pub fn exposure(&self) -> f32 {
        self.exposure_stops.exp2()
    }

    /// The scene to render: `base` with these settings (clamped) applied.
    pub fn apply(&self, base: &Scene) -> Scene {
        let s = self.clamped(base);
        let mut scene = base.clone();
        let size = |n: u32| ((n as f32 * s.resolution_scale).round() as u32).max(1);
        scene.settings = RenderSettings {
            width: size(base.settings.width),
            height: size(base.settings.height),
            samples: s.samples,
            sampler: SamplerKind::from_name(&s.sampler).unwrap_or_default(),
            max_depth: s.max_depth,
            seed: s.seed,
            adaptive: s.adaptive,
            error_estimate: s.error_estimate,
            ..base.settings
        };
        for (m, spread) in scene.materials.iter_mut().zip(&s.spreads) {
            m.spread = Spread::new((spread * s.spread_scale).min(Bound::SPREAD.max));
        }
        for (l, r) in scene.lights.iter_mut().zip(&s.light_radii) {
            l.radius = r * s.radius_scale;
        }
        scene.settings.isolate = Effect::from_name(&s.noise_from);
        scene.camera.aperture = s.aperture;
        scene.camera.focus_distance = s.focus_distance;
        scene.camera.shutter[1] = scene.camera.shutter[0] + s.shutter_length;
        scene
    }

    /// Whether going from `self` to `new` changes what the image means. Exposure is display
    /// only, and a new sample target only says how far to go: the passes so far stay valid.
    pub fn restart_needed(&self, new: &Settings) -> bool {
        let strip = |s: &Settings| Settings {
            samples: 0,
            exposure_stops: 0.0,
            error_goal_percent: 0.0,
            ..s.clone()
        };
        strip(self) != strip(new)
    }

    /// Each value of a list of named things (materials' spreads, lights' radii) after the
    /// file changed, following each thing by name: the `user`'s value where the thing was
    /// there before with the value the file still gives it, else the file's `new` one. By
    /// position, a thing added to the file would hand the user's value to whichever thing
    /// took its place.
    fn by_name(
        (old_names, new_names): (&[String], &[String]),
        (old, new): (&[f32], &[f32]),
        user: &[f32],
    ) -> Vec<f32> {
        new_names
            .iter()
            .zip(new)
            .map(|(name, &n)| {
                let was = old_names.iter().position(|m| m == name);
                match was.and_then(|j| Some((old.get(j)?, user.get(j)?))) {
                    Some((&o, &user)) if o == n => user,
                    _ => n,
                }
            })
            .collect()
    }

    /// After the scene file changed from `old_base` to `new_base`, keeps each value the user
    /// set where the file left it unchanged, and takes the file's value where it changed.
    pub fn rebase(&self, old_base: &Scene, new_base: &Scene) -> Self {
        let (old, new) = (Self::from_scene(old_base), Self::from_scene(new_base));
        let pick = |user: f32, o: Option<&f32>, n: f32| if o == Some(&n) { user } else { n };
        Self {
            samples: if old.samples == new.samples {
                self.samples
            } else {
                new.samples
            },
            sampler: if old.sampler == new.sampler {
                self.sampler.clone()
            } else {
                new.sampler
            },
            seed: if old.seed == new.seed {
                self.seed
            } else {
                new.seed
            },
            max_depth: if old.max_depth == new.max_depth {
                self.max_depth
            } else {
                new.max_depth
            },
            adaptive: if old.adaptive == new.adaptive {
                self.adaptive
            } else {
                new.adaptive
            },
            error_estimate: if old.error_estimate == new.error_estimate {
                self.error_estimate
            } else {
                new.error_estimate
            },
            spreads: Self::by_name(
                (&old_base.material_names, &new_base.material_names),
                (&old.spreads, &new.spreads),
                &self.spreads,
            ),
            light_radii: Self::by_name(
                (&old_base.light_names, &new_base.light_names),
                (&old.light_radii, &new.light_radii),
                &self.light_radii,
            ),
            aperture: pick(self.aperture, Some(&old.aperture), new.aperture),
            focus_distance: pick(
                self.focus_distance,
                Some(&old.focus_distance),
                new.focus_distance,
            ),
            shutter_length: pick(
                self.shutter_length,
                Some(&old.shutter_length),
                new.shutter_length,
            ),
            ..self.clone()
        }
    }
}

/// A setting's value as a user wrote it. Settings hold `f32`s, which JSON carries as `f64`s
/// (7.1 would read 7.099999904632568), and names, which JSON quotes.
fn shown(v: &serde_json::Value) -> String {
    match v {
        serde_json::Value::Number(n) if n.is_f64() => {
            n.as_f64().map_or(n.to_string(), |x| (x as f32).to_string())
        }
        serde_json::Value::Array(items) => {
            let items: Vec<String> = items.iter().map(shown).collect();
            format!("[{}]", items.join(","))
        }
        serde_json::Value::String(text) => text.clone(),
        other => other.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    const SRC: &str = r#"
[render]
width = 64
height = 48
[camera]
eye = [0, 1, 5]
look_at = [0, 1, 0]
[materials.chrome]
reflect = 0.9
spread = 0.1
[[lights]]
center = [0, 5, 0]
radius = 0.5
intensity = 60
[[spheres]]
center = [0, 1, 0]
radius = 1
material = "chrome"
"#;

    fn scene(src: &str) -> Scene {
        crate::scene::parse(src, Path::new("s.toml")).unwrap()
    }

    #[test]
    fn differences_show_values_as_written() {
        let base = Settings::from_scene(&scene(SRC));
        let mut now = base.clone();
        now.focus_distance = 3.0;
        now.light_radii[0] = 0.25;
        now.sampler = "sobol".into();
        let mut old = base.clone();
        old.focus_distance = 7.1;
        old.light_radii[0] = 0.8;
        old.sampler = "jittered".into();
        // As f64s these would print 7.099999904632568 and 0.800000011920929, and JSON
        // would quote the sampler's name.
        assert_eq!(
            old.differences(&now),
            [
                "focus_distance 7.1",
                "light_radii [0.8]",
                "sampler jittered"
            ]
        );
        assert!(base.differences(&base).is_empty());
    }

    #[test]
    fn apply_scales_spreads_radii_and_resolution() {
        let base = scene(SRC);
        let mut s = Settings::from_scene(&base);
        s.spread_scale = 2.0;
        s.light_radii[0] = 0.25;
        s.radius_scale = 4.0;
        s.resolution_scale = 0.25;
        let out = s.apply(&base);
        assert!((out.materials[0].spread.angle() - 0.2).abs() < 1e-6);
        assert_eq!(out.lights[0].radius, 1.0);
        assert_eq!((out.settings.width, out.settings.height), (16, 12));
    }

    #[test]
    fn clamping_tames_every_extreme() {
        let base = scene(SRC);
        let mut s = Settings::from_scene(&base);
        s.samples = 0;
        s.sampler = "nonsense".into();
        s.max_depth = 10_000;
        s.resolution_scale = f32::NAN;
        s.exposure_stops = f32::INFINITY;
        s.spreads = vec![f32::NAN, 3.0];
        s.spread_scale = -1.0;
        s.light_radii = vec![-5.0];
        s.radius_scale = f32::NAN;
        let c = s.clamped(&base);
        assert_eq!(c.samples, 1);
        assert_eq!(c.sampler, "jittered");
        assert_eq!(c.max_depth, crate::scene::MAX_DEPTH);
        assert_eq!(c.resolution_scale, 1.0);
        assert_eq!(c.exposure_stops, MAX_EXPOSURE_STOPS);
        assert_eq!(
            c.spreads,
            vec![0.1],
            "NaN falls back to the scene's value; extra entries go"
        );
        assert_eq!(
            (c.spread_scale, c.light_radii[0], c.radius_scale),
            (0.0, 0.0, 1.0)
        );
    }

    #[test]
    fn settings_from_a_file_obey_the_scene_files_bounds() {
        let base = scene(SRC);
        let good = Settings::from_scene(&base);
        assert_eq!(good.checked(&base).unwrap(), good);
        let bad = |f: fn(&mut Settings)| {
            let mut s = good.clone();
            f(&mut s);
            s.checked(&base).unwrap_err()
        };
        // A radius of 3.4e38 makes the light's radiance 0; 2^32 - 1 samples never end.
        assert!(bad(|s| s.light_radii[0] = f32::MAX)
            .starts_with("light_radii[0]: must be in [0e0, 1e9]"));
        assert!(bad(|s| s.samples = u32::MAX).starts_with("samples: must be in [1, 16777216]"));
        assert!(bad(|s| s.spreads[0] = f32::NAN).starts_with("spreads[0]"));
        assert!(bad(|s| s.spreads.push(0.1)).contains("are for 2 material(s)"));
        assert!(bad(|s| s.focus_distance = 0.0).starts_with("focus_distance"));
        assert!(bad(|s| s.resolution_scale = 0.3).starts_with("resolution_scale"));
        let adaptive = bad(|s| (s.error_estimate, s.adaptive) = (false, true));
        assert!(adaptive.contains("adaptive sampling"), "{adaptive}");
        let goal = bad(|s| (s.error_estimate, s.error_goal_percent) = (false, 1.0));
        assert!(goal.contains("error goal"), "{goal}");
    }

    #[test]
    fn without_an_estimate_adaptive_sampling_and_the_error_goal_clamp_off() {
        // The previewer's checkboxes can hold any combination; what renders is consistent.
        let base = scene(SRC);
        let mut s = Settings::from_scene(&base);
        (s.adaptive, s.error_goal_percent) = (true, 2.0);
        let on = s.clamped(&base);
        assert_eq!((on.adaptive, on.error_goal_percent), (true, 2.0));
        s.error_estimate = false;
        let off = s.clamped(&base);
        assert_eq!((off.adaptive, off.error_goal_percent), (false, 0.0));
        let scene = s.apply(&base);
        assert!(!scene.settings.error_estimate && !scene.settings.adaptive);
        assert!(
            Settings::from_scene(&base).restart_needed(&off),
            "a new pattern"
        );
        // A snapshot of an older penumbra has no such field: it estimated.
        let mut json = serde_json::to_value(Settings::from_scene(&base)).unwrap();
        json.as_object_mut().unwrap().remove("error_estimate");
        assert!(
            serde_json::from_value::<Settings>(json)
                .unwrap()
                .error_estimate
        );
    }

    #[test]
    fn only_meaningful_changes_restart() {
        let s = Settings::from_scene(&scene(SRC));
        let mut t = s.clone();
        t.exposure_stops = 2.0;
        t.samples = 1000;
        assert!(!s.restart_needed(&t), "exposure and target only");
        t.light_radii[0] = 0.1;
        assert!(s.restart_needed(&t));
    }

    #[test]
    fn rebase_keeps_user_values_the_file_did_not_touch() {
        let old = scene(SRC);
        let new = scene(&SRC.replace("radius = 0.5", "radius = 0.7"));
        let mut user = Settings::from_scene(&old);
        user.spreads[0] = 0.3;
        user.light_radii[0] = 0.2;
        user.exposure_stops = 1.0;
        let r = user.rebase(&old, &new);
        assert_eq!(
            r.spreads[0], 0.3,
            "the file kept the spread: the user's value stays"
        );
        assert_eq!(
            r.light_radii[0], 0.7,
            "the file changed the radius: its value wins"
        );
        assert_eq!(r.exposure_stops, 1.0);
    }

    #[test]
    fn rebase_follows_each_material_by_name() {
        // A material added to the file ahead of `chrome` (materials are kept in name
        // order) must not take the user's spread of `chrome`.
        let old = scene(SRC);
        let added = "[materials.brass]\nreflect = 0.5\nspread = 0.05\n[materials.chrome]";
        let new = scene(&SRC.replace("[materials.chrome]", added));
        let mut user = Settings::from_scene(&old);
        user.spreads[0] = 0.3;
        let r = user.rebase(&old, &new);
        let spread = |name: &str| {
            let i = new.material_names.iter().position(|m| m == name).unwrap();
            r.spreads[i]
        };
        assert_eq!((spread("brass"), spread("chrome")), (0.05, 0.3));
    }

    #[test]
    fn rebase_follows_each_named_light_by_name() {
        // A light added to the file ahead of `key` must not take the user's radius of
        // `key`; the unnamed light added is named by its position, "1".
        let named = SRC.replace("[[lights]]\n", "[[lights]]\nname = \"key\"\n");
        let old = scene(&named);
        let added =
            "[[lights]]\ncenter = [3, 5, 0]\nradius = 0.9\nintensity = 10\n[[lights]]\nname";
        let new = scene(&named.replacen("[[lights]]\nname", added, 1));
        assert_eq!(new.light_names, ["1", "key"]);
        let mut user = Settings::from_scene(&old);
        user.light_radii[0] = 0.2;
        let r = user.rebase(&old, &new);
        assert_eq!(r.light_radii, [0.9, 0.2]);
    }
}
