//! Rendering on a Slurm cluster without a scheduler of our own: `penumbra slurm` writes two
//! batch scripts, a job array whose task K renders share K of the passes to a film file
//! (`penumbra render --part K/N --film`), and a merge job (`penumbra merge`) that Slurm
//! starts once every task has succeeded (`--dependency=afterok`), and submits them with
//! `sbatch --parsable`. Slurm decides where and when each task runs.
//!
//! Everything lives in one folder: `render.sbatch`, `merge.sbatch`, `parts/part-NNNN.pfilm`
//! and `logs/`. Every node must see the scene, the folder and the penumbra binary at the
//! same paths (a shared file system); the film files' scene hashes catch a node that reads
//! another version of the scene.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;

/// The most array tasks: Slurm's default `MaxArraySize` of 1001 allows indices 0 to 1000.
pub const MAX_TASKS: u32 = 1000;

/// A render split into a job array and a merge job.
#[derive(Clone, Debug, PartialEq)]
pub struct Job {
    /// The scene's name, for the job names.
    pub name: String,
    /// The penumbra binary every task runs (absolute).
    pub binary: PathBuf,
    /// The scene file (absolute).
    pub scene: PathBuf,
    /// Array tasks.
    pub tasks: u32,
    /// The sample target the passes are shares of.
    pub samples: u32,
    /// The merged image (absolute).
    pub output: PathBuf,
    /// The folder of the scripts, parts and logs (absolute).
    pub dir: PathBuf,
    /// `sbatch --partition`.
    pub partition: Option<String>,
    /// `sbatch --time`, for each task and the merge.
    pub time: Option<String>,
    /// `sbatch --cpus-per-task`, and the threads each task renders on.
    pub cpus_per_task: u16,
}

/// The job ids `sbatch` gave.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Submitted {
    /// The render array.
    pub array: String,
    /// The merge job.
    pub merge: String,
}

impl Job {
    /// Checks what goes into the scripts' `#SBATCH` lines, which take no quoting.
    pub fn check(&self) -> Result<(), String> {
        let plain = |what: &str, v: &str, ok: &dyn Fn(char) -> bool| {
            if v.is_empty() || !v.chars().all(ok) {
                Err(format!("{what} `{v}` is not a plain Slurm value"))
            } else {
                Ok(())
            }
        };
        if let Some(p) = &self.partition {
            plain("--partition", p, &|c| {
                c.is_ascii_alphanumeric() || "_-.,".contains(c)
            })?;
        }
        if let Some(t) = &self.time {
            plain("--time", t, &|c| c.is_ascii_digit() || ":-".contains(c))?;
        }
        let dir = self.dir.to_string_lossy();
        if dir
            .chars()
            .any(|c| c.is_whitespace() || "'\"\\%#".contains(c))
        {
            return Err(format!(
                "the Slurm folder {dir} holds a space, quote, backslash, % or #: the scripts' #SBATCH lines cannot carry it (choose another with --dir)"
            ));
        }
        if self.tasks > self.samples {
            return Err(format!(
                "--tasks {}: more tasks than the {} passes to share (--samples)",
                self.tasks, self.samples
            ));
        }
        Ok(())
    }

    /// The film file of task `k`.
    pub fn part(&self, k: u32) -> PathBuf {
        self.dir.join("parts").join(format!("part-{k:04}.pfilm"))
    }

    fn common_lines(&self, script: &mut String, job: &str, log: &str) {
        let _ = writeln!(script, "#!/bin/bash");
        let _ = writeln!(
            script,
            "# Written by `penumbra slurm` (penumbra {}).",
            env!("CARGO_PKG_VERSION")
        );
        let _ = writeln!(script, "#SBATCH --job-name={job}");
        let _ = writeln!(script, "#SBATCH --chdir={}", self.dir.display());
        let _ = writeln!(script, "#SBATCH --output={}/logs/{log}", self.dir.display());
        if let Some(p) = &self.partition {
            let _ = writeln!(script, "#SBATCH --partition={p}");
        }
        if let Some(t) = &self.time {
            let _ = writeln!(script, "#SBATCH --time={t}");
        }
    }

    fn job_name(&self) -> String {
        let name: String = self
            .name
            .chars()
            .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
            .collect();
        format!("penumbra-{name}")
    }

    /// The job array's script: task K renders share K of N.
    pub fn render_script(&self) -> String {
        let mut s = String::new();
        self.common_lines(&mut s, &self.job_name(), "render-%A_%a.log");
        let _ = writeln!(s, "#SBATCH --array=0-{}", self.tasks - 1);
        let _ = writeln!(s, "#SBATCH --cpus-per-task={}", self.cpus_per_task);
        let _ = writeln!(
            s,
            "# Task K renders passes K*S/N to (K+1)*S/N - 1 of the {} (S) into its film file.",
            self.samples
        );
        let _ = writeln!(s, "set -euo pipefail");
        let _ = writeln!(s, "part=$(printf %04d \"$SLURM_ARRAY_TASK_ID\")");
        let _ = writeln!(
            s,
            "exec {} render {} --samples {} --part \"$SLURM_ARRAY_TASK_ID/{}\" --threads {} --film {}/parts/part-\"$part\".pfilm",
            quote(&self.binary),
            quote(&self.scene),
            self.samples,
            self.tasks,
            self.cpus_per_task,
            quote(&self.dir)
        );
        s
    }

    /// The merge job's script, submitted to run after every task succeeds.
    pub fn merge_script(&self) -> String {
        let mut s = String::new();
        self.common_lines(
            &mut s,
            &format!("{}-merge", self.job_name()),
            "merge-%j.log",
        );
        let _ = writeln!(s, "#SBATCH --kill-on-invalid-dep=yes");
        let _ = writeln!(
            s,
            "# Submitted with --dependency=afterok:ARRAY_ID: it runs once every task succeeded."
        );
        let _ = writeln!(s, "set -euo pipefail");
        let _ = write!(s, "exec {} merge", quote(&self.binary));
        for k in 0..self.tasks {
            let _ = write!(s, " \\\n  {}", quote(&self.part(k)));
        }
        let _ = writeln!(s, " \\\n  -o {}", quote(&self.output));
        s
    }

    /// Writes the scripts and folders, then submits the array and the merge job behind
    /// it. A merge that cannot be submitted cancels the array.
    pub fn submit(&self) -> Result<Submitted, String> {
        for sub in ["parts", "logs"] {
            let d = self.dir.join(sub);
            std::fs::create_dir_all(&d)
                .map_err(|e| format!("{}: cannot create: {e}", d.display()))?;
        }
        let render = self.dir.join("render.sbatch");
        let merge = self.dir.join("merge.sbatch");
        for (path, text) in [
            (&render, self.render_script()),
            (&merge, self.merge_script()),
        ] {
            crate::files::write_output(path, |w| std::io::Write::write_all(w, text.as_bytes()))
                .map_err(|e| format!("{}: cannot write: {e}", path.display()))?;
        }
        let array = sbatch(&[render.as_os_str()])?;
        let after = format!("--dependency=afterok:{array}");
        match sbatch(&[after.as_ref(), merge.as_os_str()]) {
            Ok(merge) => Ok(Submitted { array, merge }),
            Err(e) => {
                let _ = Command::new("scancel").arg(&array).status();
                Err(format!("{e}; the render array {array} was cancelled"))
            }
        }
    }
}

/// Runs `sbatch --parsable ARGS` and returns the job id it prints (`ID` or `ID;CLUSTER`).
fn sbatch(args: &[&std::ffi::OsStr]) -> Result<String, String> {
    let out = Command::new("sbatch")
        .arg("--parsable")
        .args(args)
        .output()
        .map_err(|e| {
            format!(
                "cannot run sbatch: {e} (is this a Slurm login node? --dry-run prints the scripts)"
            )
        })?;
    let stdout = String::from_utf8_lossy(&out.stdout);
    let id = stdout.trim().split(';').next().unwrap_or("").to_string();
    if !out.status.success() || id.is_empty() || !id.chars().all(|c| c.is_ascii_digit()) {
        return Err(format!(
            "sbatch failed ({}): {}",
            out.status,
            String::from_utf8_lossy(&out.stderr).trim()
        ));
    }
    Ok(id)
}

/// `path` in single quotes for a shell.
fn quote(path: &Path) -> String {
    format!("'{}'", path.to_string_lossy().replace('\'', r"'\''"))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn job() -> Job {
        Job {
            name: "demo scene".into(),
            binary: "/opt/penumbra".into(),
            scene: "/shared/it's here/demo.toml".into(),
            tasks: 3,
            samples: 64,
            output: "/shared/out/final.png".into(),
            dir: "/shared/out/final.slurm".into(),
            partition: Some("batch".into()),
            time: Some("30:00".into()),
            cpus_per_task: 4,
        }
    }

    #[test]
    fn the_array_script_renders_share_k_into_part_k() {
        let s = job().render_script();
        for line in [
            "#SBATCH --job-name=penumbra-demo_scene",
            "#SBATCH --array=0-2",
            "#SBATCH --cpus-per-task=4",
            "#SBATCH --partition=batch",
            "#SBATCH --time=30:00",
            "#SBATCH --output=/shared/out/final.slurm/logs/render-%A_%a.log",
            "exec '/opt/penumbra' render '/shared/it'\\''s here/demo.toml' --samples 64 --part \"$SLURM_ARRAY_TASK_ID/3\" --threads 4 --film '/shared/out/final.slurm'/parts/part-\"$part\".pfilm",
        ] {
            assert!(s.lines().any(|l| l == line), "no line {line} in\n{s}");
        }
    }

    #[test]
    fn the_merge_script_names_every_part_and_the_image() {
        let s = job().merge_script();
        assert!(s.contains("'/shared/out/final.slurm/parts/part-0000.pfilm' \\\n"));
        assert!(s.contains(
            "'/shared/out/final.slurm/parts/part-0002.pfilm' \\\n  -o '/shared/out/final.png'\n"
        ));
        assert!(!s.contains("part-0003"));
        assert!(s.contains("#SBATCH --kill-on-invalid-dep=yes"));
    }

    #[test]
    fn values_slurm_cannot_carry_are_refused() {
        assert!(job().check().is_ok());
        let bad = |edit: fn(&mut Job)| {
            let mut j = job();
            edit(&mut j);
            j.check().unwrap_err()
        };
        assert!(bad(|j| j.partition = Some("a b".into())).contains("--partition `a b`"));
        assert!(bad(|j| j.time = Some("1h;rm".into())).contains("--time"));
        assert!(bad(|j| j.dir = "/tmp/my out".into()).contains("--dir"));
        assert!(bad(|j| j.tasks = 65).contains("more tasks than the 64 passes"));
    }
}
