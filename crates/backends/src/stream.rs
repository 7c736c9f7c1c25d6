//! Cameras served over HTTP as MJPEG (`multipart/x-mixed-replace`), the format IP cameras and
//! BlueOS's MJPEG endpoints use and that OpenCV's `VideoCapture` opens from a URL here (its FFmpeg
//! backend): what `aquabot sim serve` streams its pool and onboard cameras as.
//!
//! `GET /<camera>.mjpg` streams a camera from its next frame on; a client that reads slowly
//! gets the newest frame, never a backlog. Binds where it is told (loopback by default).

use std::collections::BTreeMap;
use std::io::{BufRead, BufReader, Write};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::time::Duration;

const BOUNDARY: &str = "aquabotframe";

/// The newest JPEG of each camera, with a sequence number per camera.
#[derive(Default)]
struct Frames {
    latest: BTreeMap<String, (u64, Arc<Vec<u8>>)>,
}

/// An MJPEG server: publish JPEGs by camera name; clients get them as they come.
pub struct MjpegServer {
    addr: SocketAddr,
    frames: Arc<(Mutex<Frames>, Condvar)>,
    stop: Arc<AtomicBool>,
}

fn lock(m: &Mutex<Frames>) -> MutexGuard<'_, Frames> {
    m.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

impl MjpegServer {
    /// Listens on `addr` (port 0: any free port) and serves the cameras named in `cameras`.
    pub fn bind(addr: &str, cameras: &[&str]) -> std::io::Result<MjpegServer> {
        let listener = TcpListener::bind(addr)?;
        let addr = listener.local_addr()?;
        let frames = Arc::new((Mutex::new(Frames::default()), Condvar::new()));
        let stop = Arc::new(AtomicBool::new(false));
        let names: Vec<String> = cameras.iter().map(|s| s.to_string()).collect();
        {
            let (frames, stop) = (frames.clone(), stop.clone());
            std::thread::Builder::new().name("mjpeg-accept".into()).spawn(move || {
                for conn in listener.incoming() {
                    if stop.load(Ordering::Relaxed) {
                        break;
                    }
                    let Ok(conn) = conn else { continue };
                    let (frames, stop, names) = (frames.clone(), stop.clone(), names.clone());
                    let _ = std::thread::Builder::new()
                        .name("mjpeg-client".into())
                        .spawn(move || serve_client(conn, &frames, &stop, &names));
                }
            })?;
        }
        Ok(MjpegServer { addr, frames, stop })
    }

    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// The URL a client opens for `camera`.
    pub fn url(&self, camera: &str) -> String {
        format!("http://{}/{camera}.mjpg", self.addr)
    }

    /// Hands every client of `camera` this JPEG (replacing any it has not sent yet).
    pub fn publish(&self, camera: &str, jpeg: Vec<u8>) {
        let (m, cv) = &*self.frames;
        let mut f = lock(m);
        let seq = f.latest.get(camera).map_or(0, |(s, _)| s + 1);
        f.latest.insert(camera.to_string(), (seq, Arc::new(jpeg)));
        cv.notify_all();
    }
}

impl Drop for MjpegServer {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        self.frames.1.notify_all();
        // Wake the accept loop so it sees the stop flag.
        let _ = TcpStream::connect_timeout(&self.addr, Duration::from_millis(100));
    }
}

fn serve_client(mut conn: TcpStream, frames: &(Mutex<Frames>, Condvar), stop: &AtomicBool, names: &[String]) {
    let _ = conn.set_read_timeout(Some(Duration::from_secs(5)));
    let Ok(reader) = conn.try_clone() else { return };
    let mut lines = BufReader::new(reader).lines();
    let Some(Ok(request)) = lines.next() else { return };
    // Skip the request's headers.
    for line in lines.by_ref() {
        match line {
            Ok(l) if !l.is_empty() => {}
            _ => break,
        }
    }
    let path = request.split_whitespace().nth(1).unwrap_or("");
    let camera = path.trim_start_matches('/').trim_end_matches(".mjpg");
    if !request.starts_with("GET ") || !names.iter().any(|n| n == camera) {
        let body = format!("cameras: {}\n", names.iter().map(|n| format!("/{n}.mjpg")).collect::<Vec<_>>().join(" "));
        let _ = write!(
            conn,
            "HTTP/1.0 404 Not Found\r\nContent-Type: text/plain\r\nContent-Length: {}\r\n\r\n{body}",
            body.len()
        );
        return;
    }
    let header = format!(
        "HTTP/1.0 200 OK\r\nCache-Control: no-cache\r\nConnection: close\r\nContent-Type: multipart/x-mixed-replace; boundary={BOUNDARY}\r\n\r\n"
    );
    if conn.write_all(header.as_bytes()).is_err() {
        return;
    }
    let (m, cv) = frames;
    let mut sent: Option<u64> = None;
    while !stop.load(Ordering::Relaxed) {
        let jpeg = {
            let mut f = lock(m);
            loop {
                match f.latest.get(camera) {
                    Some((seq, jpeg)) if Some(*seq) != sent => {
                        sent = Some(*seq);
                        break jpeg.clone();
                    }
                    _ if stop.load(Ordering::Relaxed) => return,
                    _ => {
                        f = cv
                            .wait_timeout(f, Duration::from_millis(500))
                            .map(|(g, _)| g)
                            .unwrap_or_else(|e| e.into_inner().0)
                    }
                }
            }
        };
        let part = format!("--{BOUNDARY}\r\nContent-Type: image/jpeg\r\nContent-Length: {}\r\n\r\n", jpeg.len());
        if conn
            .write_all(part.as_bytes())
            .and_then(|()| conn.write_all(&jpeg))
            .and_then(|()| conn.write_all(b"\r\n"))
            .is_err()
        {
            return;
        }
    }
}
