"""The LLM guidance backend against a local OpenAI-compatible server started by the test."""

import json
import socket
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import pytest

from dexgys.language.guidance import GuidanceError
from dexgys.language.llm import SYSTEM_PROMPT, LLMClient, user_prompt


class _Server:
    def __init__(self):
        self.requests: list[dict] = []
        self.fail_first = 0
        self.status = 200
        outer = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, *args):
                pass

            def do_POST(self):
                body = json.loads(self.rfile.read(int(self.headers["Content-Length"])))
                outer.requests.append({"path": self.path, "body": body, "auth": self.headers.get("Authorization")})
                if outer.fail_first > 0:
                    outer.fail_first -= 1
                    self.send_response(503)
                    self.end_headers()
                    return
                if outer.status != 200:
                    self.send_response(outer.status)
                    self.end_headers()
                    return
                brief = body["messages"][1]["content"].split("Brief instruction: ")[1].split(".")[0]
                answer = {"choices": [{"message": {"role": "assistant", "content": f'"{brief}, press the trigger."'}}]}
                data = json.dumps(answer).encode()
                self.send_response(200)
                self.send_header("Content-Type", "application/json")
                self.send_header("Content-Length", str(len(data)))
                self.end_headers()
                self.wfile.write(data)

        self.httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.url = f"http://127.0.0.1:{self.httpd.server_address[1]}/v1"
        self.thread = threading.Thread(target=self.httpd.serve_forever, daemon=True)
        self.thread.start()

    def close(self):
        self.httpd.shutdown()
        self.httpd.server_close()


@pytest.fixture
def server():
    s = _Server()
    yield s
    s.close()


def test_prompts_cache_and_auth(server, tmp_path):
    client = LLMClient(server.url, "test-model", api_key="sk-test", cache_dir=tmp_path, backoff=0.01)
    text = client.guidance("To use a trigger sprayer", "forefinger touches the trigger.")
    assert text == "To use a trigger sprayer, press the trigger."
    req = server.requests[0]
    assert req["path"] == "/v1/chat/completions" and req["auth"] == "Bearer sk-test"
    msgs = req["body"]["messages"]
    assert msgs[0] == {"role": "system", "content": SYSTEM_PROMPT}
    assert msgs[1]["content"] == user_prompt("To use a trigger sprayer", "forefinger touches the trigger.")
    assert req["body"]["model"] == "test-model"
    # Second ask: from the on-disk cache, the server sees nothing.
    again = LLMClient(server.url, "test-model", cache_dir=tmp_path).guidance(
        "To use a trigger sprayer", "forefinger touches the trigger."
    )
    assert again == text and len(server.requests) == 1


def test_retries_then_succeeds(server, tmp_path):
    server.fail_first = 2
    client = LLMClient(server.url, "m", cache_dir=tmp_path, retries=3, backoff=0.01)
    assert client.guidance("To hold a mug", "thumb touches the handle.").startswith("To hold a mug")
    assert len(server.requests) == 3


def test_client_error_is_not_retried(server, tmp_path):
    server.status = 401
    client = LLMClient(server.url, "m", cache_dir=tmp_path, retries=3, backoff=0.01)
    with pytest.raises(GuidanceError, match="HTTP 401"):
        client.guidance("To hold a mug", "thumb touches the handle.")
    assert len(server.requests) == 1


def test_unreachable_endpoint_is_a_clear_error(tmp_path):
    sock = socket.socket()
    sock.bind(("127.0.0.1", 0))
    port = sock.getsockname()[1]
    sock.close()  # nothing listens there now
    client = LLMClient(f"http://127.0.0.1:{port}/v1", "m", cache_dir=tmp_path, retries=1, backoff=0.01, timeout=2)
    with pytest.raises(GuidanceError, match=rf"127\.0\.0\.1:{port}.*unreachable after 2 tries"):
        client.guidance("To hold a mug", "thumb touches the handle.")


def test_from_env(monkeypatch, tmp_path):
    monkeypatch.delenv("DEXGYS_LLM_BASE_URL", raising=False)
    with pytest.raises(GuidanceError, match="DEXGYS_LLM_BASE_URL"):
        LLMClient.from_env()
    monkeypatch.setenv("DEXGYS_LLM_BASE_URL", "http://127.0.0.1:1/v1")
    monkeypatch.setenv("DEXGYS_LLM_MODEL", "x")
    assert LLMClient.from_env(cache_dir=tmp_path).model == "x"
