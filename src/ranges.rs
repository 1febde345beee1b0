//! The one table of parameter ranges: what the scene file accepts, what the previewer's
//! controls clamp to, what a snapshot's settings must obey, and what the command line's
//! flags take. Each range is defined here once and read by all four, so they cannot
//! drift apart.

use crate::scene::file::MAX_COORDINATE;
use crate::scene::{MAX_DEPTH, MAX_RAYS_PER_HIT, MAX_SAMPLES};
use std::f32::consts::FRAC_PI_2;

/// Largest multiplier of the global spread and radius sliders.
pub const MAX_MULTIPLIER: f32 = 4.0;
/// Exposure range, in stops either side of 0.
pub const MAX_EXPOSURE_STOPS: f32 = 8.0;

/// The closed range of one real parameter.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bound {
    /// Smallest value.
    pub min: f32,
    /// Largest value.
    pub max: f32,
}

impl Bound {
    /// Reflection spread, radians: as in `materials.NAME.spread`.
    pub const SPREAD: Bound = Bound::new(0.0, FRAC_PI_2);
    /// Light radius, aperture, shutter length, scene units: as the scene file's lengths.
    pub const LENGTH: Bound = Bound::new(0.0, MAX_COORDINATE);
    /// Focus distance: in front of the lens.
    pub const FOCUS: Bound = Bound::new(1e-4, MAX_COORDINATE);
    /// The spread and radius multipliers.
    pub const MULTIPLIER: Bound = Bound::new(0.0, MAX_MULTIPLIER);
    /// Exposure, stops.
    pub const EXPOSURE: Bound = Bound::new(-MAX_EXPOSURE_STOPS, MAX_EXPOSURE_STOPS);
    /// An error goal in percent (0 = none).
    pub const ERROR_GOAL: Bound = Bound::new(0.0, 100.0);

    const fn new(min: f32, max: f32) -> Self {
        Self { min, max }
    }

    /// `v` forced into the range, NaN to `default`.
    pub fn clamp(self, v: f32, default: f32) -> f32 {
        if v.is_nan() {
            default
        } else {
            v.clamp(self.min, self.max)
        }
    }

    /// The range, for a slider.
    pub fn range(self) -> std::ops::RangeInclusive<f32> {
        self.min..=self.max
    }

    /// `v`, or an error naming `field` and the range.
    pub fn check(self, v: f32, field: &str) -> Result<f32, String> {
        if v >= self.min && v <= self.max {
            Ok(v)
        } else {
            Err(format!(
                "{field}: must be in [{:e}, {:e}], got {v:e}",
                self.min, self.max
            ))
        }
    }
}

/// The closed range of one count.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Count {
    /// Smallest value.
    pub min: u32,
    /// Largest value.
    pub max: u32,
}

impl Count {
    /// Samples per pixel (`[render] samples`, `--samples`, the target control).
    pub const SAMPLES: Count = Count::new(1, MAX_SAMPLES);
    /// Reflection recursion limit (`[render] max_depth`).
    pub const DEPTH: Count = Count::new(0, MAX_DEPTH);
    /// Rays per hit (`[render] reflection_rays`, `shadow_rays`).
    pub const RAYS_PER_HIT: Count = Count::new(1, MAX_RAYS_PER_HIT);
    /// Worker threads (`--threads`, `--cpus-per-task`): far past any core count, short of
    /// the seconds it takes to start tens of thousands.
    pub const THREADS: Count = Count::new(1, 256);

    const fn new(min: u32, max: u32) -> Self {
        Self { min, max }
    }

    /// The range as clap's integer parsers take it.
    pub fn flag_range(self) -> std::ops::RangeInclusive<i64> {
        self.min as i64..=self.max as i64
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::settings::Settings;
    use std::path::Path;

    fn scene(extra_render: &str, spread: f32) -> Result<crate::scene::Scene, String> {
        let src = format!(
            "[render]\nwidth = 4\nheight = 4\n{extra_render}\n[camera]\neye = [0, 0, 5]\nlook_at = [0, 0, 0]\n\
             [materials.m]\nreflect = 0.5\nspread = {spread:?}\n"
        );
        crate::scene::parse(&src, Path::new("s.toml")).map_err(|e| e.to_string())
    }

    #[test]
    fn the_scene_file_and_a_snapshot_s_settings_take_the_same_ranges() {
        // At each range's end both accept; just past it both refuse.
        let max = Count::SAMPLES.max;
        let at_end = scene(&format!("samples = {max}"), Bound::SPREAD.max).unwrap();
        let settings = Settings::from_scene(&at_end);
        assert!(settings.checked(&at_end).is_ok());
        assert!(scene(&format!("samples = {}", max + 1), 0.0)
            .unwrap_err()
            .contains("render.samples"));
        let past = Settings {
            samples: max + 1,
            ..settings.clone()
        };
        assert!(past.checked(&at_end).unwrap_err().starts_with("samples"));
        let over = Bound::SPREAD.max.next_up();
        assert!(scene("", over).unwrap_err().contains("materials.m.spread"));
        let past = Settings {
            spreads: vec![over],
            ..settings
        };
        assert!(past.checked(&at_end).unwrap_err().starts_with("spreads[0]"));
    }
}
