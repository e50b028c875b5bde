//! A mock Universal Robots controller on loopback (ephemeral ports) for tests of code that
//! drives `ipercept_arm::UrArm`: RTDE framing and handshake as UR's RTDE guide documents them
//! (written independently of the driver's code), a stream of data packages, and a URScript port
//! that records the lines. Shared by the arm crate's protocol tests and the CLI's `live --ur`
//! test (included there by path).

// Each including test crate uses a part of it.
#![allow(dead_code)]
// Test code: a failure is a failing test.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::io::{BufRead, BufReader, Read, Write};
use std::net::{Shutdown, SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{self, Receiver, Sender};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use ipercept_arm::UrConfig;

/// Upper bound of every wait in these tests: reached only when something is broken.
pub const WAIT: Duration = Duration::from_secs(5);
/// How often the mock robot sends a data package.
pub const MOCK_PERIOD: Duration = Duration::from_millis(8);

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Handshake {
    Normal,
    RefuseVersion,
    /// Reply NOT_FOUND for this variable index of the recipe.
    NotFound(usize),
}

#[derive(Debug, Clone, Copy)]
pub struct RobotState {
    pub pose: [f64; 6],
    pub speed: [f64; 6],
    pub force: [f64; 6],
    pub timestamp: f64,
    pub robot_mode: i32,
    pub safety_status: i32,
}

pub const STATE: RobotState = RobotState {
    pose: [0.1, 0.2, 0.3, 0.0, 0.0, 0.5],
    speed: [0.0; 6],
    force: [1.0, 2.0, 3.0, 0.1, 0.2, 0.3],
    timestamp: 100.0,
    robot_mode: 7,
    safety_status: 1,
};

#[derive(Default)]
pub struct Control {
    pub state: Mutex<Option<RobotState>>,
    /// What the client asked for in the output setup: frequency and variable names.
    pub setup: Mutex<Option<(f64, String)>>,
    pub drop_rtde: AtomicBool,
    pub drop_script: AtomicBool,
    /// Keep the RTDE connection open but send nothing.
    pub silent: AtomicBool,
    /// Send one data package of the wrong length.
    pub garble: AtomicBool,
    pub quit: AtomicBool,
}

pub struct MockUr {
    pub rtde_addr: SocketAddr,
    pub script_addr: SocketAddr,
    pub lines: Receiver<String>,
    pub control: Arc<Control>,
    pub threads: Vec<JoinHandle<()>>,
}

fn accept(listener: &TcpListener, control: &Control) -> Option<TcpStream> {
    listener.set_nonblocking(true).unwrap();
    let deadline = Instant::now() + WAIT;
    while Instant::now() < deadline && !control.quit.load(Ordering::Relaxed) {
        match listener.accept() {
            Ok((s, _)) => {
                s.set_nonblocking(false).unwrap();
                s.set_read_timeout(Some(WAIT)).unwrap();
                return Some(s);
            }
            Err(_) => std::thread::sleep(Duration::from_millis(2)),
        }
    }
    None
}

fn package(kind: u8, payload: &[u8]) -> Vec<u8> {
    let mut p = ((payload.len() + 3) as u16).to_be_bytes().to_vec();
    p.push(kind);
    p.extend_from_slice(payload);
    p
}

fn read_package(s: &mut TcpStream) -> Option<(u8, Vec<u8>)> {
    let mut h = [0u8; 3];
    s.read_exact(&mut h).ok()?;
    let size = u16::from_be_bytes([h[0], h[1]]) as usize;
    let mut payload = vec![0u8; size.checked_sub(3)?];
    s.read_exact(&mut payload).ok()?;
    Some((h[2], payload))
}

fn data_package(recipe: u8, st: &RobotState) -> Vec<u8> {
    let mut p = vec![recipe];
    for x in st.pose.iter().chain(&st.speed).chain(&st.force) {
        p.extend_from_slice(&x.to_be_bytes());
    }
    p.extend_from_slice(&st.timestamp.to_be_bytes());
    p.extend_from_slice(&st.robot_mode.to_be_bytes());
    p.extend_from_slice(&st.safety_status.to_be_bytes());
    package(b'U', &p)
}

fn text_message(text: &str) -> Vec<u8> {
    let mut p = vec![text.len() as u8];
    p.extend_from_slice(text.as_bytes());
    p.push(4);
    p.extend_from_slice(b"mock");
    p.push(0);
    package(b'M', &p)
}

fn serve_rtde(listener: TcpListener, control: Arc<Control>, handshake: Handshake) {
    let Some(mut s) = accept(&listener, &control) else {
        return;
    };
    const RECIPE: u8 = 3;
    while let Some((kind, payload)) = read_package(&mut s) {
        let reply = match kind {
            b'V' => {
                assert_eq!(payload, 2u16.to_be_bytes(), "protocol version request");
                let ok = handshake != Handshake::RefuseVersion;
                package(b'V', &[u8::from(ok)])
            }
            b'v' => {
                let mut p = Vec::new();
                for x in [5u32, 12, 0, 1234] {
                    p.extend_from_slice(&x.to_be_bytes());
                }
                package(b'v', &p)
            }
            b'O' => {
                let frequency = f64::from_be_bytes(payload[..8].try_into().unwrap());
                let names = String::from_utf8(payload[8..].to_vec()).unwrap();
                let types: Vec<&str> = names
                    .split(',')
                    .enumerate()
                    .map(|(i, n)| {
                        if handshake == Handshake::NotFound(i) {
                            "NOT_FOUND"
                        } else {
                            match n {
                                "timestamp" => "DOUBLE",
                                "robot_mode" | "safety_status" => "INT32",
                                _ => "VECTOR6D",
                            }
                        }
                    })
                    .collect();
                *control.setup.lock().unwrap() = Some((frequency, names.clone()));
                let mut p = vec![RECIPE];
                p.extend_from_slice(types.join(",").as_bytes());
                // A text message before the reply, as the controller may send one at any time.
                let mut out = text_message("setup received");
                out.extend(package(b'O', &p));
                out
            }
            b'S' => {
                s.write_all(&package(b'S', &[1])).unwrap();
                break;
            }
            other => panic!("unexpected package {other}"),
        };
        if s.write_all(&reply).is_err() {
            return;
        }
    }
    // Streaming.
    let mut k = 0u64;
    while !control.quit.load(Ordering::Relaxed) && !control.drop_rtde.load(Ordering::Relaxed) {
        let st = *control.state.lock().unwrap();
        let Some(mut st) = st else { break };
        st.timestamp += k as f64 * 0.008;
        let mut out = data_package(RECIPE, &st);
        if control.garble.load(Ordering::Relaxed) {
            // One f64 short, with a size header that says so.
            out = package(b'U', &data_package(RECIPE, &st)[3..out.len() - 8]);
        }
        if control.silent.load(Ordering::Relaxed) {
            out.clear();
        }
        if k == 5 {
            out.extend(text_message("hello"));
        }
        if s.write_all(&out).is_err() {
            return;
        }
        k += 1;
        std::thread::sleep(MOCK_PERIOD);
    }
    let _ = s.shutdown(Shutdown::Both);
}

fn serve_script(listener: TcpListener, control: Arc<Control>, lines: Sender<String>) {
    let Some(mut s) = accept(&listener, &control) else {
        return;
    };
    // The robot streams its state on this port: send some bytes the driver must drain.
    s.write_all(&[0u8; 64]).unwrap();
    s.set_read_timeout(Some(Duration::from_millis(10))).unwrap();
    let mut reader = BufReader::new(s.try_clone().unwrap());
    let mut line = String::new();
    while !control.quit.load(Ordering::Relaxed) {
        if control.drop_script.load(Ordering::Relaxed) {
            let _ = s.shutdown(Shutdown::Both);
            return;
        }
        match reader.read_line(&mut line) {
            Ok(0) => return,
            Ok(_) => {
                if line.ends_with('\n') {
                    let _ = lines.send(std::mem::take(&mut line));
                }
            }
            Err(_) => {} // timeout: keep the partial line
        }
    }
}

impl MockUr {
    pub fn start(handshake: Handshake) -> Self {
        let rtde = TcpListener::bind("127.0.0.1:0").unwrap();
        let script = TcpListener::bind("127.0.0.1:0").unwrap();
        let control = Arc::new(Control::default());
        *control.state.lock().unwrap() = Some(STATE);
        let (tx, rx) = mpsc::channel();
        let (rtde_addr, script_addr) = (rtde.local_addr().unwrap(), script.local_addr().unwrap());
        let c = Arc::clone(&control);
        let t1 = std::thread::spawn(move || serve_rtde(rtde, c, handshake));
        let c = Arc::clone(&control);
        let t2 = std::thread::spawn(move || serve_script(script, c, tx));
        Self {
            rtde_addr,
            script_addr,
            lines: rx,
            control,
            threads: vec![t1, t2],
        }
    }

    pub fn config(&self) -> UrConfig {
        let mut c = UrConfig::new("127.0.0.1");
        c.rtde_port = self.rtde_addr.port();
        c.script_port = self.script_addr.port();
        c.io_timeout = Duration::from_secs(1);
        // Generous: this machine is shared, the mock sends every 8 ms.
        c.state_timeout = Duration::from_millis(500);
        c.watchdog_timeout = Duration::from_millis(200);
        c
    }

    pub fn line(&self) -> String {
        self.lines
            .recv_timeout(WAIT)
            .expect("no URScript line within the wait")
    }

    pub fn no_line_for(&self, d: Duration) -> Option<String> {
        self.lines.recv_timeout(d).ok()
    }
}

impl Drop for MockUr {
    fn drop(&mut self) {
        self.control.quit.store(true, Ordering::Relaxed);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}
