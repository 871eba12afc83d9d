//! `pylonloc view`: the ground-station page. Serves one self-contained page
//! (`view_page.html`, compiled in) over HTTP; the browser then talks to the viz
//! stage's Foxglove WebSocket itself. Nothing from the internet, no build step.

use tiny_http::{Header, Response, Server};

const PAGE: &str = include_str!("view_page.html");

/// The page with `connect` (the viz stage's `ws://` address) as its default.
pub fn page(connect: &str) -> String {
    // The address goes into a JavaScript string literal: JSON quotes it safely.
    let quoted = serde_json::to_string(connect).unwrap_or_else(|_| "\"\"".into());
    PAGE.replace("\"__CONNECT__\"", &quoted)
}

/// Serves the page on `listen` until interrupted.
pub fn run(listen: &str, connect: &str) -> Result<(), String> {
    if !(connect.starts_with("ws://") || connect.starts_with("wss://")) {
        return Err(format!("--connect {connect}: expected ws://HOST:PORT"));
    }
    let server = Server::http(listen).map_err(|e| format!("--listen {listen}: {e}"))?;
    let addr = server
        .server_addr()
        .to_ip()
        .map_or_else(|| listen.to_owned(), |a| a.to_string());
    let body = page(connect);
    // A line a script can wait for; stdout, as the page's address is the result.
    println!("pylonloc view: http://{addr}/ (viz stage at {connect}); Ctrl-C stops");
    let html = Header::from_bytes("Content-Type", "text/html; charset=utf-8")
        .map_err(|()| "content type header".to_owned())?;
    for request in server.incoming_requests() {
        let response = match request.url().split('?').next() {
            Some("/") | Some("/index.html") => {
                Response::from_string(body.clone()).with_header(html.clone())
            }
            _ => Response::from_string("not found").with_status_code(404),
        };
        if let Err(e) = request.respond(response) {
            tracing::debug!("view: a response was not delivered ({e})");
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_page_connects_where_it_is_told_and_nowhere_else() {
        let p = page("ws://10.0.0.7:8765");
        assert!(p.contains(r#"|| "ws://10.0.0.7:8765";"#));
        assert!(!p.contains("__CONNECT__"));
        // Self-contained: no script, style or font from elsewhere.
        for needle in ["src=\"http", "href=\"http", "import ", "@import"] {
            assert!(!p.contains(needle), "{needle}");
        }
        // A quote in the address cannot end the string.
        assert!(page("ws://a\";alert(1)//").contains(r#""ws://a\";alert(1)//""#));
    }
}
