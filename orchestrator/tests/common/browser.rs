//! A headless Chromium driven over WebDriver (Debian's `chromium` and `chromium-driver`), and
//! `cotrack watch` started for a test: both stopped by PID when dropped.

use super::{cotrack, KillOnDrop};
use fantoccini::{Client, ClientBuilder, Locator};
use std::io::{BufRead, BufReader};
use std::net::TcpListener;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// `cotrack watch` with `args`; its URL (with the token) from the line it prints.
pub struct Watch {
    pub url: String,
    pub base: String,
    pub token: String,
    child: Child,
    _kill: KillOnDrop,
}

impl Watch {
    pub fn start(args: &[&str], state: Option<&Path>) -> Watch {
        let mut c = cotrack();
        c.args(["watch", "--port", "0"]).args(args).stdout(Stdio::piped()).stderr(Stdio::inherit());
        if let Some(state) = state {
            c.env("COTRACK_STATE", state);
        }
        let mut child = c.spawn().expect("cotrack watch starts");
        let kill = KillOnDrop(vec![child.id()]);
        let stdout = child.stdout.take().expect("stdout");
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines().map_while(Result::ok) {
                let _ = tx.send(line);
            }
        });
        let line = rx.recv_timeout(Duration::from_secs(30)).expect("cotrack watch printed its address");
        let url = line
            .split_whitespace()
            .find(|w| w.starts_with("http://"))
            .unwrap_or_else(|| panic!("no address in {line:?}"))
            .to_string();
        let (base, token) = url.split_once("/?token=").expect("the address carries the token");
        Watch { base: base.to_string(), token: token.to_string(), url, child, _kill: kill }
    }

    /// A GET of `path` (with `?token=` or not, as given): (status code, body).
    pub fn get(&self, path: &str) -> (u16, String) {
        http_get(&self.base, path)
    }
}

impl Drop for Watch {
    fn drop(&mut self) {
        let _ = Command::new("kill").args(["-TERM", &self.child.id().to_string()]).status();
        let deadline = Instant::now() + Duration::from_secs(5);
        while Instant::now() < deadline && matches!(self.child.try_wait(), Ok(None)) {
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

/// A plain HTTP/1.1 GET on loopback.
pub fn http_get(base: &str, path: &str) -> (u16, String) {
    http(base, "GET", path, "")
}

/// A plain HTTP/1.1 request with a JSON body (empty: none) on loopback: (status code, body).
pub fn http(base: &str, method: &str, path: &str, json: &str) -> (u16, String) {
    use std::io::{Read, Write};
    let address = base.trim_start_matches("http://");
    let mut stream = std::net::TcpStream::connect(address).expect("connects");
    stream.set_read_timeout(Some(Duration::from_secs(20))).expect("timeout");
    write!(stream, "{method} {path} HTTP/1.1\r\nHost: {address}\r\nConnection: close\r\ncontent-type: application/json\r\ncontent-length: {}\r\n\r\n{json}", json.len()).expect("request");
    let mut response = Vec::new();
    let _ = stream.read_to_end(&mut response);
    let text = String::from_utf8_lossy(&response).into_owned();
    let code = text.split_whitespace().nth(1).and_then(|c| c.parse().ok()).unwrap_or(0);
    let body = text.split_once("\r\n\r\n").map(|(_, b)| b.to_string()).unwrap_or_default();
    (code, body)
}

/// chromedriver and a headless Chromium session.
pub struct Browser {
    pub client: Client,
    _driver: KillOnDrop,
}

fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0").expect("bind").local_addr().expect("addr").port()
}

impl Browser {
    pub async fn start() -> Browser {
        let driver = which("chromedriver")
            .expect("chromedriver is missing: install Debian's chromium and chromium-driver (.ci/run does)");
        let chromium = which("chromium")
            .expect("chromium is missing: install Debian's chromium and chromium-driver (.ci/run does)");
        let port = free_port();
        #[allow(clippy::zombie_processes, reason = "killed by its PID on drop, reaped when the test ends")]
        let child = Command::new(driver)
            .arg(format!("--port={port}"))
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("chromedriver starts");
        let kill = KillOnDrop(vec![child.id()]);
        let mut caps = serde_json::Map::new();
        let args = [
            "--headless=new",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-dev-shm-usage",
            "--window-size=1400,1100",
            "--no-first-run",
            "--disable-extensions",
        ];
        caps.insert("goog:chromeOptions".into(), serde_json::json!({ "binary": chromium, "args": args }));
        let deadline = Instant::now() + Duration::from_secs(30);
        let client = loop {
            match ClientBuilder::new(hyper_util::client::legacy::connect::HttpConnector::new())
                .capabilities(caps.clone())
                .connect(&format!("http://127.0.0.1:{port}"))
                .await
            {
                Ok(c) => break c,
                Err(e) if Instant::now() < deadline => {
                    let _ = e;
                    tokio::time::sleep(Duration::from_millis(200)).await;
                }
                Err(e) => panic!("no WebDriver session with chromium: {e}"),
            }
        };
        Browser { client, _driver: kill }
    }

    /// Evaluates `script` (a `return ...` body) in the page.
    pub async fn eval(&self, script: &str) -> serde_json::Value {
        self.client.execute(script, vec![]).await.unwrap_or_else(|e| panic!("{script}: {e}"))
    }

    /// Polls `script` until it returns true, within `limit`.
    pub async fn wait_until(&self, what: &str, script: &str, limit: Duration) {
        let deadline = Instant::now() + limit;
        loop {
            if self.eval(script).await == serde_json::Value::Bool(true) {
                return;
            }
            assert!(Instant::now() < deadline, "{what}: not within {limit:?}");
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    }

    pub async fn click(&self, id: &str) {
        self.client
            .find(Locator::Id(id))
            .await
            .unwrap_or_else(|e| panic!("#{id}: {e}"))
            .click()
            .await
            .unwrap_or_else(|e| panic!("click #{id}: {e}"));
    }

    pub async fn type_into(&self, id: &str, text: &str) {
        let field = self.client.find(Locator::Id(id)).await.unwrap_or_else(|e| panic!("#{id}: {e}"));
        field.clear().await.expect("clear");
        field.send_keys(text).await.expect("type");
    }

    /// Saves a screenshot where the test's artifacts go (target/test-artifacts/).
    pub async fn screenshot(&self, name: &str) -> PathBuf {
        let png = self.client.screenshot().await.expect("screenshot");
        let dir = super::workspace().join("target").join("test-artifacts");
        std::fs::create_dir_all(&dir).expect("artifacts dir");
        let path = dir.join(name);
        std::fs::write(&path, png).expect("write screenshot");
        eprintln!("screenshot: {}", path.display());
        path
    }

    pub async fn close(self) {
        let _ = self.client.close().await;
    }
}

fn which(name: &str) -> Option<PathBuf> {
    std::env::var_os("PATH").and_then(|paths| std::env::split_paths(&paths).map(|p| p.join(name)).find(|p| p.is_file()))
}

/// A Python with the eclipse-zenoh package (the version of zenoh the workspace uses), and the
/// jsonschema and rosbags packages the checks use: a virtual environment under target/, made
/// from the Python package registry the first time.
pub fn python_with_zenoh() -> PathBuf {
    // Tests of one binary run in parallel: two making the same environment at once fail.
    static MAKING: std::sync::Mutex<()> = std::sync::Mutex::new(());
    let _one = MAKING.lock().unwrap_or_else(|p| p.into_inner());
    let venv = super::workspace().join("target").join("python-zenoh");
    let python = venv.join("bin").join("python");
    let ready = venv.join("ready-zenoh-1.10.2-jsonschema-4.26.0-rosbags-0.11.9");
    if !ready.exists() {
        let made = Command::new("python3").args(["-m", "venv"]).arg(&venv).status().expect("python3 -m venv");
        assert!(made.success(), "python3 -m venv {} failed", venv.display());
        let pip = Command::new(venv.join("bin").join("pip"))
            .args(["install", "--quiet", "eclipse-zenoh==1.10.2", "jsonschema==4.26.0", "rosbags==0.11.9"])
            .status()
            .expect("pip");
        assert!(pip.success(), "pip install eclipse-zenoh==1.10.2 jsonschema==4.26.0 rosbags==0.11.9 failed (the Python package registry must be reachable)");
        std::fs::write(&ready, "").expect("marker");
    }
    python
}
