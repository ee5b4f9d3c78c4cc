//! The command line's one form of the render settings: each flag overrides the scene file's
//! `[render]` value (the words match `scenes/README.md` and render.proto).

use clap::Args;
use tessera_job::settings::MAX_SPP;
use tessera_job::{EnvironmentSampling, LightSamplerKind, RenderSettings, SamplerKind};

/// A Mitsuba scene's parameters (`-D name=value`, repeatable), as Mitsuba's own command line
/// takes them: each overrides the scene's `<default name="…">` and travels with the job.
#[derive(Args, Clone, Debug, Default)]
pub struct DefineArgs {
    /// Set a Mitsuba scene's parameter `$NAME` (overrides its `<default>`); repeatable.
    #[arg(short = 'D', value_name = "NAME=VALUE", value_parser = tessera_scene::mitsuba::parse_define)]
    pub define: Vec<(String, String)>,
}

/// Settings that change the estimate; each overrides the scene file's `[render]` value.
#[derive(Args, Clone, Debug, Default)]
pub struct SettingsArgs {
    /// Samples per pixel, 1 ..= 2^31.
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=MAX_SPP as i64))]
    pub spp: Option<u32>,
    /// Seed of every sample stream.
    #[arg(long)]
    pub seed: Option<u64>,
    /// How direct lighting picks its one emitter: uniform | power | spatial.
    #[arg(long, value_parser = str::parse::<LightSamplerKind>)]
    pub light_sampler: Option<LightSamplerKind>,
    /// Sample streams: sobol (Owen-scrambled, the default) | independent.
    #[arg(long, value_parser = str::parse::<SamplerKind>)]
    pub sampler: Option<SamplerKind>,
    /// Maximum path segments (1 = only directly visible emitters, 2 = direct lighting). Biased;
    /// absent = unbounded with Russian roulette.
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..))]
    pub max_depth: Option<u32>,
    /// Multiple importance sampling between emitter and BSDF sampling: on (the default) | off
    /// (the seed's estimator, for comparison).
    #[arg(long, value_parser = parse_on_off)]
    pub mis: Option<bool>,
    /// How direct lighting samples an environment map: importance (by its radiance, the
    /// default) | uniform (over the sphere, for comparison).
    #[arg(long, value_parser = str::parse::<EnvironmentSampling>)]
    pub environment_sampling: Option<EnvironmentSampling>,
}

fn parse_on_off(s: &str) -> Result<bool, String> {
    match s {
        "on" => Ok(true),
        "off" => Ok(false),
        _ => Err(format!("{s:?}: expected on | off")),
    }
}

impl SettingsArgs {
    pub fn apply(&self, mut s: RenderSettings) -> RenderSettings {
        if let Some(v) = self.spp {
            s.spp = v;
        }
        if let Some(v) = self.seed {
            s.seed = v;
        }
        if let Some(v) = self.light_sampler {
            s.light_sampler = v;
        }
        if let Some(v) = self.sampler {
            s.sampler = v;
        }
        if self.max_depth.is_some() {
            s.max_depth = self.max_depth;
        }
        if let Some(v) = self.mis {
            s.mis = v;
        }
        if let Some(v) = self.environment_sampling {
            s.environment_sampling = v;
        }
        s
    }
}

/// An age as people write one: a number and a unit, `s`, `m`, `h` or `d` (`7d`, `12h`, `90m`,
/// `600s`; a bare number is seconds).
pub fn parse_age(text: &str) -> Result<std::time::Duration, String> {
    let t = text.trim();
    let (number, unit) = match t.find(|c: char| !c.is_ascii_digit()) {
        Some(at) => t.split_at(at),
        None => (t, "s"),
    };
    let n: u64 = number
        .parse()
        .map_err(|_| format!("{text:?}: expected a number and a unit, e.g. 7d, 12h, 90m, 600s"))?;
    let seconds = match unit {
        "s" => 1,
        "m" => 60,
        "h" => 3600,
        "d" => 86_400,
        _ => return Err(format!("{text:?}: the unit is s, m, h or d")),
    };
    n.checked_mul(seconds)
        .map(std::time::Duration::from_secs)
        .ok_or_else(|| format!("{text:?} is too long"))
}

#[cfg(test)]
mod age_tests {
    use super::parse_age;
    use std::time::Duration;

    #[test]
    fn ages_read_with_their_units_and_bad_ones_say_how() {
        assert_eq!(parse_age("7d"), Ok(Duration::from_secs(7 * 86_400)));
        assert_eq!(parse_age("90m"), Ok(Duration::from_secs(5400)));
        assert_eq!(parse_age("12h"), Ok(Duration::from_secs(43_200)));
        assert_eq!(parse_age("600"), Ok(Duration::from_secs(600)));
        assert_eq!(parse_age("0s"), Ok(Duration::ZERO));
        assert!(parse_age("7 weeks").unwrap_err().contains("unit"));
        assert!(parse_age("d").unwrap_err().contains("number"));
    }
}
