//! A trial's replay page (`trials/<trial>/replay.html`) in headless Chromium with the network
//! cut off (every request to a proxy that does not exist, every host name unresolvable): it
//! loads from `file://` and draws; screenshots at two slider times (`#t=`) differ where the
//! recording says a robot moved; each robot is drawn where its logged pose is (its pixel, by the
//! transform the page states on its canvas, has the robot's colour). Poses come from `run.mcap`
//! read with the `mcap` crate and prost, independently of the report's own reader.
//!
//! Needs Debian's `chromium` (`./scripts/test` installs it when missing).

use std::io::Read as _;
use std::path::{Path, PathBuf};
use std::process::Output;

use integration_tests::{Run, describe, headless_chromium, scratch};
use prost::Message as _;

/// Headless Chromium with no network at all (any request goes to a closed port, any name fails
/// to resolve), at one device pixel per CSS pixel, on one page.
fn browse(profile: &Path, url: &str, extra: &[String]) -> Output {
    let mut args: Vec<String> = [
        "--force-device-scale-factor=1",
        "--window-size=1500,900",
        "--proxy-server=127.0.0.1:9",
        "--host-resolver-rules=MAP * ~NOTFOUND",
    ]
    .map(String::from)
    .to_vec();
    args.extend_from_slice(extra);
    headless_chromium(profile, url, &args)
}

/// An RGB(A) 8-bit PNG as rows of RGB pixels (what Chromium's screenshots are).
struct Image {
    width: usize,
    height: usize,
    rgb: Vec<[u8; 3]>,
}

impl Image {
    fn decode(png: &[u8]) -> Image {
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n", "not a PNG");
        let (mut at, mut idat) = (8, Vec::new());
        let (mut width, mut height, mut channels) = (0, 0, 0);
        while at + 8 <= png.len() {
            let len = u32::from_be_bytes(png[at..at + 4].try_into().unwrap()) as usize;
            let kind = &png[at + 4..at + 8];
            let data = &png[at + 8..at + 8 + len];
            match kind {
                b"IHDR" => {
                    width = u32::from_be_bytes(data[0..4].try_into().unwrap()) as usize;
                    height = u32::from_be_bytes(data[4..8].try_into().unwrap()) as usize;
                    assert_eq!((data[8], data[12]), (8, 0), "8-bit, not interlaced");
                    channels = match data[9] {
                        2 => 3,
                        6 => 4,
                        other => panic!("PNG colour type {other}"),
                    };
                }
                b"IDAT" => idat.extend_from_slice(data),
                _ => {}
            }
            at += 12 + len;
        }
        let mut raw = Vec::new();
        flate2::read::ZlibDecoder::new(&idat[..]).read_to_end(&mut raw).expect("inflate");
        let stride = width * channels;
        let mut prev = vec![0u8; stride];
        let mut rgb = Vec::with_capacity(width * height);
        for y in 0..height {
            let line = &raw[y * (stride + 1)..(y + 1) * (stride + 1)];
            let mut cur = line[1..].to_vec();
            for i in 0..stride {
                let a = if i >= channels { cur[i - channels] as i32 } else { 0 };
                let b = prev[i] as i32;
                let c = if i >= channels { prev[i - channels] as i32 } else { 0 };
                let add = match line[0] {
                    0 => 0,
                    1 => a,
                    2 => b,
                    3 => (a + b) / 2,
                    4 => {
                        let p = a + b - c;
                        let (pa, pb, pc) = ((p - a).abs(), (p - b).abs(), (p - c).abs());
                        if pa <= pb && pa <= pc {
                            a
                        } else if pb <= pc {
                            b
                        } else {
                            c
                        }
                    }
                    f => panic!("PNG filter {f}"),
                };
                cur[i] = cur[i].wrapping_add(add as u8);
            }
            rgb.extend(cur.chunks(channels).map(|p| [p[0], p[1], p[2]]));
            prev = cur;
        }
        Image { width, height, rgb }
    }

    fn at(&self, x: f64, y: f64) -> [u8; 3] {
        let (x, y) = (x.round() as usize, y.round() as usize);
        assert!(x < self.width && y < self.height, "({x}, {y}) outside {}x{}", self.width, self.height);
        self.rgb[y * self.width + x]
    }
}

fn close(a: [u8; 3], b: [u8; 3]) -> bool {
    a.iter().zip(b).all(|(x, y)| (i32::from(*x) - i32::from(y)).abs() <= 12)
}

/// Per control tick (s): every robot's (x, y); and every people scene: walking persons' (x, y).
type Poses = Vec<(f64, Vec<[f64; 2]>)>;

fn read_recording(path: &Path) -> (Poses, Poses) {
    let bytes = std::fs::read(path).expect("run.mcap");
    let (mut robots, mut people) = (Vec::new(), Vec::new());
    for m in mcap::MessageStream::new(&bytes).expect("an MCAP file") {
        let m = m.expect("a message");
        let t = m.log_time as f64 * 1e-9;
        match m.channel.topic.as_str() {
            "/tf" => {
                let tf = foxglove::messages::FrameTransforms::decode(&m.data[..]).unwrap();
                let at = tf.transforms.iter().map(|f| f.translation.unwrap()).map(|v| [v.x, v.y]);
                robots.push((t, at.collect()));
            }
            "/people" => {
                let u = foxglove::messages::SceneUpdate::decode(&m.data[..]).unwrap();
                let walking = u.entities.iter().filter(|e| e.metadata.iter().any(|kv| kv.value == "true"));
                let at = walking.map(|e| e.cylinders[0].pose.unwrap().position.unwrap()).map(|v| [v.x, v.y]);
                people.push((t, at.collect()));
            }
            _ => {}
        }
    }
    (robots, people)
}

fn at_time(list: &Poses, t: f64) -> &[[f64; 2]] {
    &list.iter().find(|(s, _)| (s - t).abs() < 1e-6).unwrap_or_else(|| panic!("no sample at {t} s")).1
}

fn apart(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// Two frame times 10 s apart where every robot is clear of the others and of every walking
/// person at both, and some robot moved more than 1 m between them.
fn pick_times(robots: &Poses, people: &Poses) -> (f64, f64) {
    let clear = |t: f64| {
        let r = at_time(robots, t);
        let p = people.iter().find(|(s, _)| (s - t).abs() < 1e-6).map_or(&[][..], |(_, p)| &p[..]);
        r.iter().enumerate().all(|(i, a)| {
            r.iter().skip(i + 1).all(|b| apart(*a, *b) > 1.0) && p.iter().all(|b| apart(*a, *b) > 1.5)
        })
    };
    for s in (20..200).step_by(5) {
        let (t1, t2) = (s as f64, s as f64 + 10.0);
        let moved = at_time(robots, t1).iter().zip(at_time(robots, t2)).any(|(a, b)| apart(*a, *b) > 1.0);
        if moved && clear(t1) && clear(t2) {
            return (t1, t2);
        }
    }
    panic!("no two moments with the robots clear of each other and moving");
}

/// The canvas's stated transform and place on the page, from the page's DOM once drawn.
struct Transform {
    scale: f64,
    ox: f64,
    oy: f64,
    left: f64,
    top: f64,
}

impl Transform {
    fn pixel(&self, p: [f64; 2]) -> (f64, f64) {
        (self.left + 1.0 + self.ox + p[0] * self.scale, self.top + 1.0 + self.oy - p[1] * self.scale)
    }
}

fn attribute(dom: &str, name: &str) -> f64 {
    let key = format!("data-{name}=\"");
    let at = dom.find(&key).unwrap_or_else(|| panic!("no {key} in the page")) + key.len();
    dom[at..at + dom[at..].find('"').unwrap()].parse().unwrap()
}

fn run_grid() -> PathBuf {
    let out = scratch("replay");
    let run = out.join("run");
    let o = Run::preset("grid-test").methods("saude").duration("4m").output(&run);
    assert!(o.status.success(), "{}", describe(&o));
    run
}

/// `recorder::read` (what the report reads) against the independent decoding and the trial's
/// own files.
fn check_reader(trial: &Path, robots: &Poses, people: &Poses) {
    let rec = recorder::read::read(&trial.join("run.mcap")).expect("recorder::read");
    assert_eq!(rec.team, 2);
    assert_eq!(rec.tick_s.len(), robots.len(), "one pose per control tick");
    for (i, (t, at)) in robots.iter().enumerate() {
        assert!((rec.tick_s[i] - t).abs() < 1e-9);
        for (k, p) in at.iter().enumerate() {
            assert_eq!([rec.poses[k][i][0], rec.poses[k][i][1]], *p, "robot {k} at {t} s");
        }
    }
    assert_eq!(rec.people.len(), robots.len(), "people at every control tick");
    for ((t, walking), (u, scene)) in people.iter().zip(&rec.people) {
        assert_eq!(t, u);
        let read: Vec<[f64; 2]> = scene.iter().filter(|p| p.walking).map(|p| [p.x, p.y]).collect();
        assert_eq!(&read, walking, "people at {t} s");
    }
    assert!(rec.people.iter().any(|(_, p)| p.iter().any(|p| p.walking)), "someone walks");
    assert!(
        rec.people.iter().any(|(_, p)| p.iter().any(|p| !p.walking)),
        "someone rests (walk 60 s, rest 30 s)"
    );
    // grid-test's wall closes at 60 s over 2 s: a scene at t = 0, then one per control tick of the move.
    assert!(rec.walls.len() >= 20, "{} wall scenes", rec.walls.len());
    assert!(rec.walls.iter().any(|(_, w)| w[0].closed) && !rec.walls[0].1[0].closed);
    let visits = std::fs::read_to_string(trial.join("visits.csv")).unwrap().lines().count() - 1;
    assert_eq!(rec.events.iter().filter(|e| e.topic == "/visits").count(), visits);
    assert!(rec.events.windows(2).all(|w| w[0].time_s <= w[1].time_s), "events by time");
    assert_eq!(rec.idleness.len(), 241, "idleness every second of the 4 minutes, 0 included");
    assert_eq!(rec.idleness_vertices.len(), 25);
}

#[test]
fn the_replay_page_draws_the_recorded_poses_offline_and_moves_with_the_slider() {
    let run = run_grid();
    let trial = run.join("trials/saude-2r-t1");
    let page = trial.join("replay.html");
    let html = std::fs::read_to_string(&page).expect("replay.html");
    let data = std::fs::read_to_string(trial.join("replay-data.js")).expect("replay-data.js");
    for text in [&html, &data] {
        assert!(!text.contains("http://") && !text.contains("https://"), "the page names a network address");
    }
    assert!(html.contains("<script src=\"replay-data.js\">"), "the data comes by <script src>");
    let index = std::fs::read_to_string(run.join("index.html")).unwrap();
    assert!(index.contains("href=\"trials/saude-2r-t1/replay.html\""), "index.html links the replay");

    let (robots, people) = read_recording(&trial.join("run.mcap"));
    assert!(!people.is_empty(), "grid-test has a walking person: /people is recorded");
    check_reader(&trial, &robots, &people);
    let (t1, t2) = pick_times(&robots, &people);
    let dir = run.parent().unwrap();
    let url = |t: f64| format!("file://{}#t={t}", page.display());

    // Offline, the page loads its data and draws (it marks the body when done).
    let o = browse(&dir.join("profile-dom"), &url(t1), &["--dump-dom".to_string()]);
    assert!(o.status.success(), "{}", describe(&o));
    let dom = String::from_utf8_lossy(&o.stdout).to_string();
    assert!(dom.contains("data-ready=\"1\""), "the page did not finish drawing offline:\n{dom}");
    assert!(!dom.contains("data-error"), "{dom}");
    assert_eq!(attribute(&dom, "t"), t1, "the page is at #t");
    let tr = Transform {
        scale: attribute(&dom, "scale"),
        ox: attribute(&dom, "ox"),
        oy: attribute(&dom, "oy"),
        left: attribute(&dom, "left"),
        top: attribute(&dom, "top"),
    };

    let shot = |t: f64, name: &str| {
        let file = dir.join(name);
        let o = browse(
            &dir.join(format!("profile-{name}")),
            &url(t),
            &[format!("--screenshot={}", file.display())],
        );
        assert!(o.status.success(), "{}", describe(&o));
        Image::decode(&std::fs::read(&file).expect("a screenshot"))
    };
    let (a, b) = (shot(t1, "t1.png"), shot(t2, "t2.png"));
    let data_colours: Vec<[u8; 3]> = data
        .match_indices("\"colour\":\"#")
        .map(|(i, m)| {
            let hex = &data[i + m.len()..i + m.len() + 6];
            [0, 2, 4].map(|k| u8::from_str_radix(&hex[k..k + 2], 16).unwrap())
        })
        .collect();
    assert_eq!(data_colours.len(), 2, "one colour per robot");

    for (k, colour) in data_colours.iter().enumerate() {
        let (p1, p2) = (at_time(&robots, t1)[k], at_time(&robots, t2)[k]);
        let (x1, y1) = tr.pixel(p1);
        let (x2, y2) = tr.pixel(p2);
        assert!(
            close(a.at(x1, y1), *colour),
            "robot {k} at {t1} s is not drawn at {p1:?} ({x1:.0}, {y1:.0}): {:?}",
            a.at(x1, y1)
        );
        assert!(
            close(b.at(x2, y2), *colour),
            "robot {k} at {t2} s is not drawn at {p2:?}: {:?}",
            b.at(x2, y2)
        );
        if apart(p1, p2) > 1.0 {
            // Where it was, it is gone; where it is, it was not.
            assert!(!close(b.at(x1, y1), *colour), "robot {k} still drawn at its {t1} s place at {t2} s");
            assert!(!close(a.at(x2, y2), *colour), "robot {k} already drawn at its {t2} s place at {t1} s");
        }
    }
    let differing = a.rgb.iter().zip(&b.rgb).filter(|(p, q)| p != q).count();
    assert!(differing > 50, "the two screenshots differ in only {differing} pixels");
}
