//! The serial line: opening a port, reading a bounded line, draining, writing.

use std::io::IsTerminal;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use serialport::{ClearBuffer, SerialPort};

use super::{LinkError, MAX_DRAIN_BYTES, MAX_DRAIN_MS, MAX_LINE_BYTES, MAX_REPLY_BYTES};

/// Refuses a path that is not a terminal before the serial library touches it (a FIFO,
/// a regular file, a directory, `/dev/null`): opening one with the terminal settings
/// fails with a message that does not say so, or blocks.
fn check_terminal(path: &str) -> Result<(), LinkError> {
    use std::os::unix::fs::{FileTypeExt, OpenOptionsExt};
    let not = |what: &str| LinkError::NotATerminal {
        port: path.into(),
        what: what.into(),
    };
    let kind = match std::fs::metadata(path) {
        Ok(m) => m.file_type(),
        // Missing or unreadable: the serial library's own message says which.
        Err(_) => return Ok(()),
    };
    if kind.is_dir() {
        return Err(not("a directory"));
    }
    if kind.is_fifo() {
        return Err(not("a FIFO"));
    }
    if kind.is_socket() {
        return Err(not("a socket"));
    }
    if kind.is_file() {
        return Err(not("a regular file"));
    }
    if kind.is_block_device() {
        return Err(not("a block device"));
    }
    if kind.is_char_device() {
        // Non-blocking and without becoming the controlling terminal, as the serial
        // library opens it: a serial port without carrier would block a plain open.
        let file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .custom_flags(libc::O_NOCTTY | libc::O_NONBLOCK)
            .open(path);
        if let Ok(f) = file {
            if !f.is_terminal() {
                return Err(not("a character device that is not a terminal"));
            }
        }
    }
    Ok(())
}

/// Opens a serial port at 8N1, no flow control.
pub(crate) fn open_port(path: &str, baud: u32) -> Result<Box<dyn SerialPort>, LinkError> {
    check_terminal(path)?;
    serialport::new(path, baud)
        .data_bits(serialport::DataBits::Eight)
        .parity(serialport::Parity::None)
        .stop_bits(serialport::StopBits::One)
        .flow_control(serialport::FlowControl::None)
        .timeout(Duration::from_millis(20))
        .open()
        .map_err(|e| LinkError::Open {
            port: path.into(),
            message: e.to_string(),
        })
}

/// One wait for a line.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) enum Line {
    /// A non-empty line, trimmed.
    Text(String),
    /// The deadline passed.
    Timeout,
    /// Over [`MAX_LINE_BYTES`] without a line end, or [`MAX_REPLY_BYTES`] consumed
    /// without a non-empty line: the bytes so far are dropped.
    Overlong(usize),
}

/// Reads bytes into `buffer` until a CR or LF ends a non-empty line, `deadline`, or the
/// byte bounds; `stop` is honoured within the port's read timeout.
pub(crate) fn read_line(
    port: &mut dyn SerialPort,
    buffer: &mut Vec<u8>,
    deadline: Instant,
    stop: &AtomicBool,
    during: &str,
) -> Result<Line, LinkError> {
    let mut consumed = 0usize;
    loop {
        if let Some(end) = buffer.iter().position(|b| *b == b'\r' || *b == b'\n') {
            let line: Vec<u8> = buffer.drain(..=end).collect();
            consumed += line.len();
            let text = String::from_utf8_lossy(&line[..line.len() - 1])
                .trim()
                .to_string();
            if std::env::var_os("COINCIDE_TRACE_SERIAL").is_some() {
                eprintln!("serial< {}", coincide_arm::escape_text(&text));
            }
            if line.len() > MAX_LINE_BYTES {
                return Ok(Line::Overlong(line.len()));
            }
            if !text.is_empty() {
                return Ok(Line::Text(text));
            }
            if consumed > MAX_REPLY_BYTES {
                return Ok(Line::Overlong(consumed));
            }
            continue;
        }
        if buffer.len() > MAX_LINE_BYTES {
            let n = buffer.len();
            buffer.clear();
            return Ok(Line::Overlong(consumed + n));
        }
        if stop.load(Ordering::SeqCst) {
            return Err(LinkError::Stopped {
                during: during.into(),
            });
        }
        if Instant::now() >= deadline {
            return Ok(Line::Timeout);
        }
        let mut chunk = [0u8; 64];
        match port.read(&mut chunk) {
            Ok(0) => {
                return Err(LinkError::Disconnected {
                    message: "end of file".into(),
                })
            }
            Ok(n) => buffer.extend_from_slice(&chunk[..n]),
            Err(e)
                if e.kind() == std::io::ErrorKind::TimedOut
                    || e.kind() == std::io::ErrorKind::Interrupted
                    || e.kind() == std::io::ErrorKind::WouldBlock => {}
            Err(e) => {
                return Err(LinkError::Disconnected {
                    message: e.to_string(),
                })
            }
        }
    }
}

/// Drops whatever the line holds: a late or partial reply. Ends once the line has been
/// quiet for the port's read timeout; a line that keeps talking past
/// [`MAX_DRAIN_BYTES`] or [`MAX_DRAIN_MS`] is [`LinkError::Flood`].
pub(crate) fn drain(
    port: &mut dyn SerialPort,
    buffer: &mut Vec<u8>,
    stop: &AtomicBool,
    during: &str,
) -> Result<(), LinkError> {
    buffer.clear();
    let _ = port.clear(ClearBuffer::Input);
    let clock = Instant::now();
    let mut bytes = 0usize;
    let mut sink = [0u8; 256];
    loop {
        if stop.load(Ordering::SeqCst) {
            return Err(LinkError::Stopped {
                during: during.into(),
            });
        }
        match port.read(&mut sink) {
            Ok(0) => break,
            Ok(n) => bytes += n,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            // Quiet for the read timeout (or the line failed: the next read says so).
            Err(_) => break,
        }
        let ms = clock.elapsed().as_millis() as u64;
        if bytes > MAX_DRAIN_BYTES || ms > MAX_DRAIN_MS {
            return Err(LinkError::Flood {
                during: during.into(),
                bytes,
                ms,
            });
        }
    }
    buffer.clear();
    Ok(())
}

pub(crate) fn write_all(port: &mut dyn SerialPort, bytes: &[u8]) -> Result<(), LinkError> {
    port.write_all(bytes)
        .and_then(|()| port.flush())
        .map_err(|e| LinkError::Disconnected {
            message: e.to_string(),
        })
}
