//! The viewer's window: winit's event loop, pumped by the session between frames
//! (`EventLoopExtPumpEvents`, X11 and Wayland), so the session keeps control of its loop and a
//! structure switch keeps the window; frames go to the window through softbuffer's CPU
//! framebuffer. Input becomes [`Action`]s: left drag orbits, right or middle drag pans, the
//! wheel dollies, keys are sent as characters (the session maps them to its key table) or by
//! name (Tab, arrows, F1, Enter, Backspace, Escape).

use std::num::NonZeroU32;
use std::rc::Rc;
use std::time::{Duration, Instant};

use anyhow::{anyhow, Result};
use winit::application::ApplicationHandler;
use winit::dpi::PhysicalSize;
use winit::event::{ElementState, MouseButton, MouseScrollDelta, WindowEvent};
use winit::event_loop::{ActiveEventLoop, EventLoop};
use winit::keyboard::{Key, NamedKey};
use winit::platform::pump_events::{EventLoopExtPumpEvents, PumpStatus};
use winit::window::{Window as Win, WindowId};

use super::run::Frontend;
use super::session::Action;

type Surface = softbuffer::Surface<Rc<Win>, Rc<Win>>;

/// What the event handler keeps between pumps.
struct App {
    size: (usize, usize),
    window: Option<Rc<Win>>,
    surface: Option<Surface>,
    actions: Vec<Action>,
    /// Left (orbit) and right/middle (pan) buttons held.
    orbit: bool,
    pan: bool,
    cursor: Option<(f64, f64)>,
    error: Option<String>,
}

impl App {
    fn open(&mut self, el: &ActiveEventLoop) -> Result<()> {
        let attrs = Win::default_attributes()
            .with_title("isoaccel view")
            .with_inner_size(PhysicalSize::new(self.size.0 as u32, self.size.1 as u32));
        let w = Rc::new(el.create_window(attrs)?);
        let ctx = softbuffer::Context::new(w.clone()).map_err(|e| anyhow!("{e}"))?;
        let surface = Surface::new(&ctx, w.clone()).map_err(|e| anyhow!("{e}"))?;
        self.window = Some(w);
        self.surface = Some(surface);
        Ok(())
    }
}

impl ApplicationHandler for App {
    fn resumed(&mut self, el: &ActiveEventLoop) {
        if self.window.is_none() && self.error.is_none() {
            if let Err(e) = self.open(el) {
                self.error = Some(format!("{e}"));
            }
        }
    }

    fn window_event(&mut self, _el: &ActiveEventLoop, _id: WindowId, event: WindowEvent) {
        match event {
            WindowEvent::CloseRequested | WindowEvent::Destroyed => {
                self.actions.push(Action::Close)
            }
            WindowEvent::Resized(s) if s.width > 0 && s.height > 0 => {
                self.actions
                    .push(Action::Resize(s.width as usize, s.height as usize));
            }
            WindowEvent::KeyboardInput { event, .. } if event.state == ElementState::Pressed => {
                let a = match &event.logical_key {
                    Key::Named(NamedKey::Tab) => Some(Action::Key("Tab")),
                    Key::Named(NamedKey::ArrowUp) => Some(Action::Key("Up")),
                    Key::Named(NamedKey::ArrowDown) => Some(Action::Key("Down")),
                    Key::Named(NamedKey::F1) => Some(Action::Key("F1")),
                    Key::Named(NamedKey::Enter) => Some(Action::Enter),
                    Key::Named(NamedKey::Backspace) => Some(Action::Backspace),
                    Key::Named(NamedKey::Escape) => Some(Action::Escape),
                    Key::Character(s) => s.chars().next().map(Action::Char),
                    _ => None,
                };
                self.actions.extend(a);
            }
            WindowEvent::MouseInput { state, button, .. } => {
                let down = state == ElementState::Pressed;
                match button {
                    MouseButton::Left => self.orbit = down,
                    MouseButton::Right | MouseButton::Middle => self.pan = down,
                    _ => {}
                }
            }
            WindowEvent::CursorMoved { position, .. } => {
                if let Some((x, y)) = self.cursor {
                    let (dx, dy) = ((position.x - x) as f32, (position.y - y) as f32);
                    if self.orbit {
                        self.actions.push(Action::Orbit(dx, dy));
                    } else if self.pan {
                        self.actions.push(Action::Pan(dx, dy));
                    }
                }
                self.cursor = Some((position.x, position.y));
            }
            WindowEvent::CursorLeft { .. } => self.cursor = None,
            WindowEvent::MouseWheel { delta, .. } => {
                let steps = match delta {
                    MouseScrollDelta::LineDelta(_, y) => y,
                    MouseScrollDelta::PixelDelta(p) => (p.y / 40.0) as f32,
                };
                self.actions.push(Action::Dolly(steps));
            }
            _ => {}
        }
    }
}

/// The window.
pub struct Window {
    event_loop: EventLoop<()>,
    app: App,
}

impl Window {
    /// Open a window of `size` pixels; an error when there is no display to open it on.
    pub fn open(size: (usize, usize)) -> Result<Window> {
        let event_loop = EventLoop::new().map_err(|e| anyhow!(without_location(&e.to_string())))?;
        let mut w = Window {
            event_loop,
            app: App {
                size,
                window: None,
                surface: None,
                actions: Vec::new(),
                orbit: false,
                pan: false,
                cursor: None,
                error: None,
            },
        };
        // The window is made when the loop first resumes.
        let start = Instant::now();
        while w.app.window.is_none() && w.app.error.is_none() {
            if let PumpStatus::Exit(code) = w
                .event_loop
                .pump_app_events(Some(Duration::from_millis(10)), &mut w.app)
            {
                return Err(anyhow!("the event loop ended at once (code {code})"));
            }
            if start.elapsed() > Duration::from_secs(10) {
                return Err(anyhow!("no window after 10 s"));
            }
        }
        if let Some(e) = w.app.error.take() {
            return Err(anyhow!(e));
        }
        Ok(w)
    }
}

/// winit's OS errors start `os error at FILE:LINE: `; the message is what follows.
fn without_location(e: &str) -> String {
    match e.strip_prefix("os error at ") {
        Some(rest) => rest
            .split_once(": ")
            .map_or(rest, |(_, msg)| msg)
            .to_string(),
        None => e.to_string(),
    }
}

impl Frontend for Window {
    fn poll(&mut self, wait: Option<Duration>) -> Result<Vec<Action>> {
        let timeout = wait.unwrap_or(Duration::ZERO);
        if let PumpStatus::Exit(_) = self
            .event_loop
            .pump_app_events(Some(timeout), &mut self.app)
        {
            self.app.actions.push(Action::Close);
        }
        if let Some(e) = self.app.error.take() {
            return Err(anyhow!("window: {e}"));
        }
        Ok(std::mem::take(&mut self.app.actions))
    }

    fn present(&mut self, pixels: &[u32], (w, h): (usize, usize)) -> Result<()> {
        let (Some(win), Some(surface)) = (&self.app.window, &mut self.app.surface) else {
            return Ok(());
        };
        let inner = win.inner_size();
        let (Some(sw), Some(sh)) = (NonZeroU32::new(inner.width), NonZeroU32::new(inner.height))
        else {
            return Ok(());
        };
        surface
            .resize(sw, sh)
            .map_err(|e| anyhow!("window: resizing the framebuffer: {e}"))?;
        let mut buf = surface
            .buffer_mut()
            .map_err(|e| anyhow!("window: the framebuffer: {e}"))?;
        // The frame is the window's size except just after a resize; then it is clipped (or
        // the rest is black) until the next frame.
        let (bw, bh) = (sw.get() as usize, sh.get() as usize);
        for y in 0..bh {
            let row = &mut buf[y * bw..(y + 1) * bw];
            if y < h {
                let n = bw.min(w);
                row[..n].copy_from_slice(&pixels[y * w..y * w + n]);
                row[n..].fill(0);
            } else {
                row.fill(0);
            }
        }
        buf.present()
            .map_err(|e| anyhow!("window: presenting the frame: {e}"))
    }
}
