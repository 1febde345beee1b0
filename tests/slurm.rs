//! `penumbra slurm` on a real Slurm: a private single-node cluster started in a temporary
//! folder (munged on its own socket; slurmctld and slurmd with their own config, ports,
//! state and logs, all under that folder), a 4-task render array and its merge job, and
//! the merged image compared with one render bit for bit.
//!
//! It needs Slurm and munge installed, so it is ignored by a plain `cargo test`; CI
//! installs them and runs it every time. By hand:
//! `apt-get install --no-install-recommends slurmctld slurmd slurm-client munge` then
//! `cargo test --test slurm -- --ignored`. Without Slurm it fails, saying so, rather than
//! passing.

mod common;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

/// Every sampled dimension in use, with the Poisson-disk sampler.
fn scene() -> String {
    common::EFFECTS_SCENE.replace("samples = 21", "samples = 24\nsampler = \"poisson\"")
}

/// The daemons of the private cluster, stopped (by their process ids) when dropped.
struct Cluster {
    dir: PathBuf,
    conf: PathBuf,
    daemons: Vec<(&'static str, Child)>,
}

impl Drop for Cluster {
    fn drop(&mut self) {
        // Running jobs outlive slurmd: cancel them while the daemons are up.
        let _ = self
            .command("scancel")
            .arg(format!("--user={}", user()))
            .arg("--full")
            .status();
        for (_, child) in self.daemons.iter_mut().rev() {
            let _ = child.kill();
            let _ = child.wait();
        }
    }
}

fn installed(tool: &str) -> bool {
    Command::new("sh")
        .arg("-c")
        .arg(format!("command -v {tool}"))
        .output()
        .is_ok_and(|o| o.status.success())
}

/// The user running the test.
fn user() -> String {
    let out = Command::new("id").arg("-un").output().unwrap();
    String::from_utf8_lossy(&out.stdout).trim().to_string()
}

/// A TCP port nobody listens on just now.
fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

fn run(cmd: &mut Command) -> Output {
    let out = cmd.output().unwrap_or_else(|e| panic!("{cmd:?}: {e}"));
    assert!(
        out.status.success(),
        "{cmd:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

impl Cluster {
    fn start(dir: &Path) -> Cluster {
        for tool in [
            "munged",
            "mungekey",
            "slurmctld",
            "slurmd",
            "sbatch",
            "squeue",
            "sinfo",
        ] {
            assert!(
                installed(tool),
                "{tool} is not installed: apt-get install --no-install-recommends slurmctld slurmd slurm-client munge"
            );
        }
        let sub = |s: &str| {
            let d = dir.join(s);
            std::fs::create_dir_all(&d).unwrap();
            d
        };
        let (munge, state, spool, log) = (sub("munge"), sub("state"), sub("spool"), sub("log"));
        // munged refuses a socket folder others cannot enter.
        run(Command::new("chmod").arg("755").arg(&munge));
        let key = munge.join("munge.key");
        run(Command::new("mungekey").arg("-c").arg("-k").arg(&key));
        let socket = munge.join("munge.sock");
        let mut cluster = Cluster {
            dir: dir.to_path_buf(),
            conf: dir.join("slurm.conf"),
            daemons: Vec::new(),
        };
        let munged = Command::new("munged")
            .arg("-F")
            .arg(format!("--socket={}", socket.display()))
            .arg(format!("--key-file={}", key.display()))
            .arg(format!("--pid-file={}", munge.join("munged.pid").display()))
            .arg(format!("--seed-file={}", munge.join("seed").display()))
            .arg(format!("--log-file={}", log.join("munged.log").display()))
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        cluster.daemons.push(("munged", munged));
        wait_for("munged's socket", Duration::from_secs(10), || {
            socket.exists()
        });
        let node = String::from_utf8(run(Command::new("slurmd").arg("-C")).stdout).unwrap();
        let node = node.lines().next().unwrap().to_string();
        let host = node
            .split_whitespace()
            .next()
            .and_then(|n| n.strip_prefix("NodeName="))
            .unwrap()
            .to_string();
        // The node's topology as slurmd sees it, with less memory than it has.
        let node: Vec<String> = node
            .split_whitespace()
            .map(|kv| match kv.split_once('=') {
                Some(("RealMemory", _)) => "RealMemory=500".into(),
                _ => kv.to_string(),
            })
            .collect();
        let mut conf = String::new();
        for line in [
            "ClusterName=penumbra-test".to_string(),
            format!("SlurmctldHost={host}(127.0.0.1)"),
            format!("SlurmctldPort={}", free_port()),
            format!("SlurmdPort={}", free_port()),
            // The daemons run as whoever runs the test (root in CI, anyone by hand).
            format!("SlurmUser={}", user()),
            format!("SlurmdUser={}", user()),
            "AuthType=auth/munge".into(),
            "CredType=cred/munge".into(),
            format!("AuthInfo=socket={}", socket.display()),
            format!("StateSaveLocation={}", state.display()),
            format!("SlurmdSpoolDir={}", spool.display()),
            format!("SlurmctldPidFile={}", dir.join("slurmctld.pid").display()),
            format!("SlurmdPidFile={}", dir.join("slurmd.pid").display()),
            format!("SlurmctldLogFile={}", log.join("slurmctld.log").display()),
            format!("SlurmdLogFile={}", log.join("slurmd.log").display()),
            format!("PlugStackConfig={}", dir.join("plugstack.conf").display()),
            "MailProg=/bin/true".into(),
            "ProctrackType=proctrack/linuxproc".into(),
            "TaskPlugin=task/none".into(),
            "JobAcctGatherType=jobacct_gather/none".into(),
            "AccountingStorageType=accounting_storage/none".into(),
            "JobCompType=jobcomp/none".into(),
            "SelectType=select/cons_tres".into(),
            "SelectTypeParameters=CR_Core".into(),
            // Array tasks start at once, not every 3 s; a merge behind a failed task is
            // cancelled rather than left waiting.
            "SchedulerParameters=batch_sched_delay=0".into(),
            "DependencyParameters=kill_invalid_depend".into(),
            "MpiDefault=none".into(),
            "ReturnToService=2".into(),
            "MinJobAge=600".into(),
            format!("{} NodeAddr=127.0.0.1 State=UNKNOWN", node.join(" ")),
            format!("PartitionName=test Nodes={host} Default=YES MaxTime=INFINITE State=UP"),
        ] {
            let _ = writeln!(conf, "{line}");
        }
        std::fs::write(dir.join("plugstack.conf"), "").unwrap();
        std::fs::write(&cluster.conf, conf).unwrap();
        for daemon in ["slurmctld", "slurmd"] {
            let out = std::fs::File::create(log.join(format!("{daemon}.out"))).unwrap();
            let child = Command::new(daemon)
                .arg("-D")
                .arg("-f")
                .arg(&cluster.conf)
                .stdout(out.try_clone().unwrap())
                .stderr(out)
                .spawn()
                .unwrap();
            cluster.daemons.push((daemon, child));
        }
        wait_for("the node to be idle", Duration::from_secs(30), || {
            let out = cluster.command("sinfo").args(["-h", "-o", "%T"]).output();
            out.is_ok_and(|o| String::from_utf8_lossy(&o.stdout).trim() == "idle")
        });
        cluster
    }

    /// A Slurm client command that finds this cluster.
    fn command(&self, program: &str) -> Command {
        let mut c = Command::new(program);
        c.env("SLURM_CONF", &self.conf);
        c
    }

    /// Every log of the cluster and its jobs, for a failure's message.
    fn logs(&self) -> String {
        let mut text = String::new();
        for sub in ["log", "job/logs"] {
            let Ok(entries) = std::fs::read_dir(self.dir.join(sub)) else {
                continue;
            };
            for e in entries.flatten() {
                let body = std::fs::read_to_string(e.path()).unwrap_or_default();
                let tail: Vec<&str> = body.lines().rev().take(15).collect();
                let tail: Vec<&str> = tail.into_iter().rev().collect();
                let _ = writeln!(text, "== {}\n{}", e.path().display(), tail.join("\n"));
            }
        }
        text
    }
}

fn wait_for(what: &str, limit: Duration, mut ready: impl FnMut() -> bool) {
    let start = Instant::now();
    while !ready() {
        assert!(start.elapsed() < limit, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(250));
    }
}

#[test]
#[ignore = "needs Slurm and munge: apt-get install --no-install-recommends slurmctld slurmd slurm-client munge; then cargo test --test slurm -- --ignored (CI does)"]
fn a_slurm_job_array_and_merge_equal_one_render_bit_for_bit() {
    let dir = common::fresh_dir("slurm", "e2e");
    std::fs::write(dir.join("scene.toml"), scene()).unwrap();
    let cluster = Cluster::start(&dir);
    let bin = env!("CARGO_BIN_EXE_penumbra");
    let out = cluster
        .command(bin)
        .args([
            "slurm",
            "scene.toml",
            "--tasks",
            "4",
            "-o",
            "final.pfm",
            "--dir",
            "job",
        ])
        .current_dir(&dir)
        .output()
        .unwrap();
    let said = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success(),
        "penumbra slurm: {}\n{}",
        String::from_utf8_lossy(&out.stderr),
        cluster.logs()
    );
    // "submitted the render array A (4 tasks) and the merge job M (...)"
    let ids: Vec<&str> = said
        .split(|c: char| !c.is_ascii_digit())
        .filter(|w| !w.is_empty())
        .collect();
    assert!(said.contains("(4 tasks)"), "{said}");
    let (array, merge) = (ids[0], ids[2]);
    assert!(said.contains(&format!(
        "the image will be at {}",
        dir.join("final.pfm").display()
    )));
    wait_for("the jobs to finish", Duration::from_secs(180), || {
        let q = cluster
            .command("squeue")
            .args(["-h", "-j", &format!("{array},{merge}")])
            .output()
            .unwrap();
        q.stdout.is_empty()
    });
    let merged = std::fs::read(dir.join("final.pfm"))
        .unwrap_or_else(|e| panic!("no merged image ({e}):\n{}", cluster.logs()));
    let parts = std::fs::read_dir(dir.join("job/parts")).unwrap().count();
    assert_eq!(parts, 4, "one film file per task");
    let single = Command::new(bin)
        .args(["render", "scene.toml", "-o", "single.pfm"])
        .current_dir(&dir)
        .output()
        .unwrap();
    assert!(single.status.success());
    let single = std::fs::read(dir.join("single.pfm")).unwrap();
    assert!(merged == single, "the merged image differs from one render");
    let log = std::fs::read_dir(dir.join("job/logs"))
        .unwrap()
        .flatten()
        .find(|e| e.file_name().to_string_lossy().starts_with("merge-"))
        .map(|e| std::fs::read_to_string(e.path()).unwrap())
        .unwrap();
    assert!(
        log.contains("merged 4 part(s) of scene: all 24 passes"),
        "{log}"
    );
}
