//! Job webhooks through the service, received on the loopback as a dispatcher receives them:
//! signed, retried until answered with a 2xx, one per final job (successful or dismissed), and
//! refused at submission where the server's allow-list does not hold the URL. The survival of
//! a SIGKILL is `adversarial::a_webhook_due_when_the_server_is_killed_is_delivered_after_restart`.

use crate::api::{App, endless_request, problem, request};
use crate::common::LIVENESS_S;
use crate::common::webhook_receiver::{Receiver, SECRET, allowing, signed_by};
use flightrisk::config::ServerConfig;
use reqwest::StatusCode;
use serde_json::{Value, json};
use std::time::Duration;

async fn submit(app: &App, body: &Value) -> Value {
    let resp = app.post("/v1/assessment-jobs", body).await;
    assert_eq!(resp.status(), StatusCode::ACCEPTED);
    resp.json().await.unwrap()
}

/// A successful job's webhook is POSTed to its `callback_url` with the job's final status,
/// signed over the body, and retried after a 503 until a 204 (the same body and delivery id
/// each time); a dismissed job's webhook says so. The job's status shows the delivery.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_finished_job_calls_back_signed_and_retries_until_answered() {
    let receiver = Receiver::start(&[503, 204]).await;
    let config = ServerConfig {
        webhooks: allowing(&format!("{}/hooks", receiver.base)),
        ..ServerConfig::default()
    };
    let app = App::start(config, None).await;
    let mut body = request(32, 4);
    let url = format!("{}/hooks/dispatch?order=42", receiver.base);
    body["callback_url"] = json!(url);
    let accepted = submit(&app, &body).await;
    assert_eq!(accepted["callback"]["status"], "pending", "{accepted}");
    assert_eq!(accepted["callback"]["attempts"], 0);
    assert_eq!(accepted["callback"]["url"], url.as_str());
    let id = accepted["id"].as_str().unwrap().to_string();

    let delivered = |j: &Value| j["callback"]["status"] == "delivered";
    let job = app.wait_for_job(&id, delivered, LIVENESS_S).await;
    assert!(delivered(&job), "{job}");
    assert_eq!(job["status"], "successful");
    assert_eq!(job["callback"]["attempts"], 2, "a 503, then a 204: {job}");
    assert!(job["callback"]["delivered_at"].is_string(), "{job}");
    let posts = receiver.received();
    assert_eq!(posts.len(), 2);
    for post in &posts {
        assert_eq!(post.target, "/hooks/dispatch?order=42");
        assert_eq!(post.header("content-type"), "application/json");
        assert_eq!(post.header("flightrisk-event"), "job.finished");
        assert_eq!(post.header("flightrisk-delivery"), id);
        let signature = post.header("flightrisk-signature-256");
        assert!(signed_by(SECRET, &post.body, signature), "{signature}");
        assert!(
            !signed_by("another-secret-of-at-least-32-bytes", &post.body, signature),
            "the signature depends on the secret"
        );
        let event = post.json();
        assert_eq!(event["event"], "job.finished");
        assert_eq!(event["job"]["id"], id.as_str());
        assert_eq!(event["job"]["status"], "successful");
        assert_eq!(
            event["job"]["links"]["result"],
            format!("/v1/jobs/{id}/result")
        );
        assert!(event["job"].get("callback").is_none(), "{event}");
    }
    assert_eq!(posts[0].body, posts[1].body, "a retry sends the same body");
    // The first attempt's answer is on record while the retry waits.
    let mut tampered = posts[0].body.to_vec();
    tampered[10] ^= 1;
    assert!(!signed_by(
        SECRET,
        &tampered,
        posts[0].header("flightrisk-signature-256")
    ));

    let mut long = endless_request();
    long["callback_url"] = json!(format!("{}/hooks/long", receiver.base));
    let accepted = submit(&app, &long).await;
    let long_id = accepted["id"].as_str().unwrap().to_string();
    let resp = app.delete(&format!("/v1/jobs/{long_id}")).await;
    assert_eq!(resp.status(), StatusCode::OK);
    let posts = receiver.wait_for(3, Duration::from_secs(LIVENESS_S)).await;
    assert_eq!(posts.len(), 3);
    let event = posts[2].json();
    assert_eq!(event["job"]["id"], long_id.as_str());
    assert_eq!(event["job"]["status"], "dismissed");
    assert_eq!(posts[2].target, "/hooks/long");
    let listed: Value = app.get("/v1/jobs?limit=10").await.json().await.unwrap();
    let shown: Vec<&Value> = listed["jobs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|j| &j["callback"]["status"])
        .collect();
    assert_eq!(shown.len(), 2);
    assert!(
        shown.iter().all(|s| *s == "delivered" || *s == "pending"),
        "{listed}"
    );
    app.stop().await;
}

/// A `callback_url` this server may not POST to is refused before any job exists, naming the
/// field: outside the allow-list, https, with a password, on a synchronous assessment, and on
/// a server that sends no webhooks at all.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_callback_url_the_server_may_not_post_to_is_a_422() {
    let config = ServerConfig {
        webhooks: allowing("http://127.0.0.1:9/hooks/"),
        ..ServerConfig::default()
    };
    let app = App::start(config, None).await;
    let refused = |url: &str, path: &'static str| {
        let mut body = request(8, 1);
        body["callback_url"] = json!(url);
        let app = &app;
        async move {
            problem(
                app.post(path, &body).await,
                StatusCode::UNPROCESSABLE_ENTITY,
            )
            .await
        }
    };
    for (url, says) in [
        (
            "http://127.0.0.1:9/elsewhere",
            "not under any of this server's webhook_allow",
        ),
        ("http://127.0.0.1:10/hooks/x", "not under any"),
        ("https://127.0.0.1:9/hooks/x", "plain HTTP only"),
        ("http://me:pw@127.0.0.1:9/hooks/x", "password"),
        ("http://127.0.0.1:9/hooks/../admin", "'..'"),
        ("no url", "not a URL"),
    ] {
        let p = refused(url, "/v1/assessment-jobs").await;
        assert_eq!(p["errors"][0]["field"], "callback_url", "{p}");
        let detail = p["errors"][0]["detail"].as_str().unwrap();
        assert!(detail.contains(says), "{url}: {detail}");
    }
    let p = refused("http://127.0.0.1:9/hooks/x", "/v1/assessments").await;
    assert_eq!(p["errors"][0]["field"], "callback_url", "{p}");
    assert!(
        p["errors"][0]["detail"]
            .as_str()
            .unwrap()
            .contains("/v1/assessment-jobs")
    );
    let jobs: Value = app.get("/v1/jobs").await.json().await.unwrap();
    assert_eq!(jobs["total"], 0, "no job was stored: {jobs}");
    app.stop().await;

    let plain = App::start(ServerConfig::default(), None).await;
    let mut body = request(8, 1);
    body["callback_url"] = json!("http://127.0.0.1:9/hooks/x");
    let p = problem(
        plain.post("/v1/assessment-jobs", &body).await,
        StatusCode::UNPROCESSABLE_ENTITY,
    )
    .await;
    assert!(
        p["errors"][0]["detail"]
            .as_str()
            .unwrap()
            .contains("sends no webhooks"),
        "{p}"
    );
    plain.stop().await;
}
