//! Fault tolerance with real processes on loopback: a learner (`thermoloco learner`) and two actors
//! (`thermoloco-actor`). kill -9 an actor during collection: the iteration completes under the
//! straggler rule and the restarted actor rejoins; SIGSTOP an actor past the deadline: the learner
//! goes on, and after SIGCONT the actor's stale chunks are rejected and it catches up; kill -9 the
//! learner: restarted on the same port it resumes from its last checkpoint, the actors reconnect by
//! themselves, and no iteration is counted twice. The learner's Prometheus endpoint reports the
//! iterations and the dropped sessions.

use std::io::{BufRead, BufReader};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use thermoloco_tests::{binary, free_port};

const CONFIG: &str = r#"
seed = 3
threads = 1
checkpoint_every = 1
keep_checkpoints = 1000

[env]
num_envs = 8

[env.terrain]
kind = "flat"

[ppo]
steps_per_env = 8

[curriculum]
terrain = false

[budget]
nominal_samples = 10000000

[remote]
deadline_s = 3.0
heartbeat_interval_ms = 200
heartbeat_timeout_s = 1.5
"#;

struct Cluster {
    dir: PathBuf,
    port: u16,
    /// The learner's Prometheus endpoint (a new port at each start).
    metrics_port: u16,
    learner: Option<Child>,
    actors: Vec<Option<Child>>,
}

impl Cluster {
    fn new() -> Self {
        let dir = std::env::temp_dir().join(format!("thermoloco-faults-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("config.toml"), CONFIG).unwrap();
        Self { dir, port: free_port(), metrics_port: 0, learner: None, actors: vec![None, None] }
    }

    fn start_learner(&mut self) {
        let name = format!(
            "learner-{}.log",
            std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap().as_millis()
        );
        let log = std::fs::File::create(self.dir.join(name)).unwrap();
        self.metrics_port = free_port();
        let child = Command::new(binary("thermoloco"))
            .args(["learner", "--listen", &format!("127.0.0.1:{}", self.port)])
            .args(["--metrics-listen", &format!("127.0.0.1:{}", self.metrics_port), "--config"])
            .arg(self.dir.join("config.toml"))
            .args(["--run-dir"])
            .arg(self.dir.join("run"))
            .args(["--token", "sesame"])
            .stdout(Stdio::piped())
            .stderr(log)
            .spawn()
            .unwrap();
        self.learner = Some(child);
        // Drain stdout in the background (iteration lines) so the pipe never fills.
        let stdout = self.learner.as_mut().unwrap().stdout.take().unwrap();
        std::thread::spawn(move || for _ in BufReader::new(stdout).lines() {});
    }

    fn start_actor(&mut self, index: usize) {
        let log = std::fs::File::create(self.dir.join(format!("actor-{index}.log"))).unwrap();
        let child = Command::new(binary("thermoloco-actor"))
            .args(["--learner", &format!("http://127.0.0.1:{}", self.port), "--token", "sesame"])
            .args(["--envs", "4", "--threads", "1", "--max-backoff-s", "0.5", "--name", &format!("actor-{index}")])
            .stdout(Stdio::null())
            .stderr(log)
            .spawn()
            .unwrap();
        self.actors[index] = Some(child);
    }

    fn signal(&self, child: &Child, signal: &str) {
        let status = Command::new("kill").args([signal, &child.id().to_string()]).status().unwrap();
        assert!(status.success());
    }

    /// Iterations logged so far, with the number of actors whose rollouts each used.
    fn iterations(&self) -> Vec<(u64, u64)> {
        let Ok(text) = std::fs::read_to_string(self.dir.join("run").join("metrics.jsonl")) else {
            return Vec::new();
        };
        text.lines()
            .filter_map(|line| serde_json::from_str::<serde_json::Value>(line).ok())
            .map(|row| (row["iteration"].as_u64().unwrap(), row["gather"]["actors"].as_u64().unwrap()))
            .collect()
    }

    /// The value of the Prometheus sample `name{stage="nominal"}` the learner serves now.
    fn scrape(&self, name: &str) -> f64 {
        use std::io::{Read, Write};
        let mut stream = std::net::TcpStream::connect(("127.0.0.1", self.metrics_port)).unwrap();
        stream.write_all(b"GET /metrics HTTP/1.1\r\nHost: localhost\r\nConnection: close\r\n\r\n").unwrap();
        let mut text = String::new();
        stream.read_to_string(&mut text).unwrap();
        assert!(text.starts_with("HTTP/1.1 200"), "metrics endpoint: {text}");
        let prefix = format!("{name}{{stage=\"nominal\"}} ");
        let line = text.lines().find(|line| line.starts_with(&prefix));
        let line = line.unwrap_or_else(|| panic!("no {prefix} in the metrics:\n{text}"));
        line[prefix.len()..].trim().parse().unwrap()
    }

    fn wait_for(&self, what: &str, timeout_s: u64, done: impl Fn(&[(u64, u64)]) -> bool) -> Vec<(u64, u64)> {
        let started = Instant::now();
        loop {
            let iterations = self.iterations();
            if done(&iterations) {
                return iterations;
            }
            assert!(started.elapsed() < Duration::from_secs(timeout_s), "timed out waiting for {what}: {iterations:?}");
            std::thread::sleep(Duration::from_millis(100));
        }
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        for child in self.actors.iter_mut().flatten().chain(self.learner.as_mut()) {
            let _ = child.kill();
            let _ = child.wait();
        }
        if !std::thread::panicking() {
            let _ = std::fs::remove_dir_all(&self.dir);
        } else {
            eprintln!("logs kept in {}", self.dir.display());
        }
    }
}

fn last(iterations: &[(u64, u64)]) -> u64 {
    iterations.last().map_or(0, |row| row.0)
}

fn count_with_both(iterations: &[(u64, u64)], after: u64) -> usize {
    iterations.iter().filter(|row| row.0 > after && row.1 == 2).count()
}

#[test]
fn actors_and_learner_survive_kills_and_stops() {
    let mut cluster = Cluster::new();
    cluster.start_learner();
    cluster.start_actor(0);
    cluster.start_actor(1);
    let start = cluster.wait_for("3 iterations with both actors", 120, |rows| count_with_both(rows, 0) >= 3);

    // kill -9 an actor while it collects: iterations go on without it, then with it again.
    let mut victim = cluster.actors[0].take().unwrap();
    cluster.signal(&victim, "-KILL");
    victim.wait().unwrap();
    let killed_at = last(&start);
    let rows = cluster
        .wait_for("iterations after the kill", 60, |rows| rows.iter().any(|row| row.0 > killed_at && row.1 == 1));
    cluster.start_actor(0);
    let rejoin = last(&rows);
    cluster.wait_for("the restarted actor rejoining", 60, |rows| count_with_both(rows, rejoin) >= 2);

    // SIGSTOP an actor past the deadline: the learner goes on; after SIGCONT it catches up.
    let stopped = cluster.actors[1].take().unwrap();
    cluster.signal(&stopped, "-STOP");
    let stopped_at = last(&cluster.iterations());
    let rows = cluster
        .wait_for("iterations during the stop", 60, |rows| rows.iter().filter(|row| row.0 > stopped_at).count() >= 2);
    cluster.signal(&stopped, "-CONT");
    cluster.actors[1] = Some(stopped);
    let resumed = last(&rows);
    let rows = cluster.wait_for("the stopped actor catching up", 60, |rows| count_with_both(rows, resumed) >= 2);

    // The Prometheus endpoint tells the same story: iterations, waiting, lag and dropped sessions.
    let iteration = cluster.scrape("thermoloco_iteration");
    assert!(iteration >= last(&rows) as f64, "metrics at iteration {iteration}, the log at {}", last(&rows));
    // The killed actor and the stopped one (which outlived its heartbeat timeout) were dropped.
    assert!(cluster.scrape("thermoloco_sessions_dropped_total") >= 2.0, "the dropped sessions are not counted");
    assert!(cluster.scrape("thermoloco_chunks_accepted_total") > 0.0);
    assert!(cluster.scrape("thermoloco_gather_wait_seconds") >= 0.0);
    assert_eq!(cluster.scrape("thermoloco_policy_lag_max"), 0.0, "synchronous PPO uses no lagging rollout");

    // kill -9 the learner: restarted, it resumes and the actors come back by themselves.
    let mut learner = cluster.learner.take().unwrap();
    cluster.signal(&learner, "-KILL");
    learner.wait().unwrap();
    let before_restart = last(&cluster.iterations());
    cluster.start_learner();
    let rows = cluster
        .wait_for("the resumed learner with both actors", 120, |rows| count_with_both(rows, before_restart) >= 2);
    let numbers: Vec<u64> = rows.iter().map(|row| row.0).collect();
    for pair in numbers.windows(2) {
        assert!(pair[1] > pair[0], "an iteration was counted twice: {numbers:?}");
    }
    let resumed_from = numbers.iter().position(|number| *number > before_restart).unwrap();
    assert!(resumed_from > 0 && numbers[resumed_from] <= before_restart + 2, "the learner did not resume: {numbers:?}");
}
