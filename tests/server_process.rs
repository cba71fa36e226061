//! The `relmo serve` binary as a process: SIGKILL during an ingest loses
//! nothing acknowledged, shows nothing half-written and resumes the task;
//! SIGTERM drains and flushes.

mod common;

use std::path::Path;
use std::process::{Child, Command};
use std::time::{Duration, Instant};

use serde_json::Value;

struct Server {
    child: Child,
    base: String,
}

impl Server {
    fn start(data_dir: &Path) -> Server {
        let (child, base) = common::spawn_server(data_dir);
        Server { child, base }
    }

    fn signal(&self, sig: &str) {
        let ok = Command::new("kill")
            .arg(format!("-{sig}"))
            .arg(self.child.id().to_string())
            .status()
            .unwrap();
        assert!(ok.success());
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

async fn get(c: &reqwest::Client, url: String) -> (u16, Value) {
    let r = c.get(url).send().await.unwrap();
    (r.status().as_u16(), r.json().await.unwrap_or(Value::Null))
}

#[tokio::test]
async fn sigterm_drains_and_flushes() {
    let dir = tempfile::tempdir().unwrap();
    let c = reqwest::Client::new();
    let mut s = Server::start(dir.path());
    let form = reqwest::multipart::Form::new()
        .part(
            "motion",
            reqwest::multipart::Part::bytes(std::fs::read(common::fixture("stick.amc")).unwrap())
                .file_name("stick.amc"),
        )
        .part(
            "skeleton",
            reqwest::multipart::Part::bytes(std::fs::read(common::fixture("stick.asf")).unwrap())
                .file_name("stick.asf"),
        );
    let t: Value = c
        .post(format!("{}/v1/motions", s.base))
        .multipart(form)
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    let id = t["id"].as_str().unwrap().to_string();
    let start = Instant::now();
    loop {
        let (_, t) = get(&c, format!("{}/v1/tasks/{id}", s.base)).await;
        if t["state"] == "succeeded" {
            break;
        }
        assert!(start.elapsed() < Duration::from_secs(30), "{t}");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    s.signal("TERM");
    let start = Instant::now();
    let status = loop {
        if let Some(st) = s.child.try_wait().unwrap() {
            break st;
        }
        assert!(
            start.elapsed() < Duration::from_secs(15),
            "the server did not stop on SIGTERM"
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    assert!(status.success(), "{status:?}");
    drop(s);
    let s = Server::start(dir.path());
    let (code, page) = get(&c, format!("{}/v1/motions", s.base)).await;
    assert_eq!((code, page["total"].as_u64()), (200, Some(1)), "{page}");
}

#[tokio::test]
async fn sigkill_during_ingest_keeps_acknowledged_motions_whole() {
    let Some(data) = common::data_dir() else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let c = reqwest::Client::new();
    let s = Server::start(dir.path());
    // Every AMC of two HDM05 actors in one request, so that the task is still running when killed.
    let mut form = reqwest::multipart::Form::new().part(
        "skeleton",
        reqwest::multipart::Part::bytes(std::fs::read(data.join("hdm05/HDM_bd.asf")).unwrap())
            .file_name("HDM_bd.asf"),
    );
    let mut n = 0;
    for row in common::motions(&data) {
        if row.rel.starts_with("hdm05/") && row.rel.contains("/HDM_bd_") {
            let name = row.path.file_name().unwrap().to_string_lossy().to_string();
            form = form.part(
                "motion",
                reqwest::multipart::Part::bytes(std::fs::read(&row.path).unwrap()).file_name(name),
            );
            n += 1;
        }
    }
    let t: Value = c
        .post(format!("{}/v1/motions", s.base))
        .multipart(form)
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    let task_id = t["id"].as_str().unwrap().to_string();
    // Kill once a few motions are stored but before all are.
    let start = Instant::now();
    let acknowledged: Vec<String> = loop {
        let (_, t) = get(&c, format!("{}/v1/tasks/{task_id}", s.base)).await;
        let done = t["progress"]["done"].as_u64().unwrap_or(0);
        if done >= 3 || t["state"] == "succeeded" {
            s.signal("KILL");
            break t["motion_ids"]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_str().unwrap().to_string())
                .collect();
        }
        assert!(start.elapsed() < Duration::from_secs(60), "{t}");
        tokio::time::sleep(Duration::from_millis(2)).await;
    };
    drop(s);
    let s = Server::start(dir.path());
    let (_, page) = get(&c, format!("{}/v1/motions?limit=1000", s.base)).await;
    let stored: Vec<Value> = page["results"].as_array().unwrap().clone();
    assert!(stored.len() <= n);
    for id in &acknowledged {
        assert!(
            stored.iter().any(|m| m["id"] == id.as_str()),
            "acknowledged motion {id} lost"
        );
    }
    // Nothing half-written: every listed motion has its features and its file.
    for m in &stored {
        let id = m["id"].as_str().unwrap();
        let (code, f) = get(&c, format!("{}/v1/motions/{id}/features", s.base)).await;
        assert_eq!(code, 200, "{id}: {f}");
        assert_eq!(f["n_frames"], m["n_frames"]);
        let (code, tr) = get(&c, format!("{}/v1/motions/{id}/trajectories", s.base)).await;
        assert_eq!(code, 200, "{id}");
        assert_eq!(
            tr["positions"].as_array().unwrap().len() as u64,
            m["n_frames"].as_u64().unwrap()
        );
    }
    // The interrupted task ran again from its stored bytes: every file of
    // the acknowledged upload is stored, and the task says so.
    let start = Instant::now();
    let t = loop {
        let (_, t) = get(&c, format!("{}/v1/tasks/{task_id}", s.base)).await;
        if t["state"] == "succeeded" || t["state"] == "failed" {
            break t;
        }
        assert!(start.elapsed() < Duration::from_secs(120), "{t}");
        tokio::time::sleep(Duration::from_millis(20)).await;
    };
    assert_eq!(t["state"], "succeeded", "{t}");
    assert_eq!(t["motion_ids"].as_array().unwrap().len(), n, "{t}");
    let (_, page) = get(&c, format!("{}/v1/motions?limit=1000", s.base)).await;
    assert_eq!(page["total"].as_u64(), Some(n as u64), "{page}");
}
