//! The head of an HTTP/1.1 message on a raw connection, for what passes a
//! WebSocket handshake on (the gateway's Foxglove door, `haptic foxglove`):
//! read up to its blank line, and its header lines written.

use tokio::io::{AsyncRead, AsyncReadExt};

/// Reads from `from` until the blank line that ends an HTTP head, at most
/// `max` bytes of it: the head's length and everything read (what follows
/// the head, such as a server's first WebSocket frames, is kept after it).
/// A connection closed before the end, or a longer head, is an error
/// saying so.
pub async fn read(
    from: &mut (impl AsyncRead + Unpin),
    max: usize,
) -> std::io::Result<(usize, Vec<u8>)> {
    let mut buf = Vec::with_capacity(1024);
    loop {
        if let Some(end) = buf.windows(4).position(|w| w == b"\r\n\r\n") {
            return Ok((end + 4, buf));
        }
        if buf.len() > max {
            return Err(std::io::Error::other(format!(
                "its head is longer than {max} bytes"
            )));
        }
        let mut chunk = [0u8; 4096];
        let n = from.read(&mut chunk).await?;
        if n == 0 {
            return Err(std::io::Error::new(
                std::io::ErrorKind::UnexpectedEof,
                "closed before the end of its head",
            ));
        }
        buf.extend_from_slice(&chunk[..n]);
    }
}

/// Appends the header line `name: value` to a head being written.
pub fn push_header(head: &mut Vec<u8>, name: &[u8], value: &[u8]) {
    head.extend_from_slice(name);
    head.extend_from_slice(b": ");
    head.extend_from_slice(value);
    head.extend_from_slice(b"\r\n");
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test]
    async fn a_head_is_read_to_its_blank_line_and_what_follows_is_kept() {
        let mut from: &[u8] =
            b"HTTP/1.1 101 Switching Protocols\r\nupgrade: websocket\r\n\r\n\x81\x02hi";
        let (end, buf) = read(&mut from, 1024).await.unwrap();
        assert_eq!(&buf[end..], b"\x81\x02hi");
        assert!(buf[..end].ends_with(b"websocket\r\n\r\n"));
        let mut cut: &[u8] = b"GET / HTTP/1.1\r\nhost: x\r\n";
        let e = read(&mut cut, 1024).await.unwrap_err();
        assert_eq!(e.kind(), std::io::ErrorKind::UnexpectedEof);
        let long = vec![b'a'; 9000];
        let e = read(&mut long.as_slice(), 4096).await.unwrap_err();
        assert!(e.to_string().contains("longer than 4096 bytes"), "{e}");
    }
}
