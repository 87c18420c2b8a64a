"""What the credential check costs (app/api/security.py).

    python benchmarks/access_bench.py [--keys 1 3 100] [--requests 2000]

1. The check alone: ``AccessPolicy.check_client`` with a valid X-API-Key among N keys (one SHA-256 and N
   constant-time comparisons), and ``check_admin``, in microseconds per call.
2. End to end through the ASGI app (the middleware, routing, the guard, the handler): ``GET /v1/models``
   on an app without keys and on one with keys and the key sent, best of 5 rounds; the service is a
   stub that lists no model, so the difference is the guard's and the extra header's. No server, no
   worker: a request that runs a model takes 10^4 to 10^6 times longer.
"""

from __future__ import annotations

import argparse
import asyncio
import os
import time
import timeit

import httpx
from starlette.requests import Request

from app.api.security import AccessPolicy
from app.main import create_app
from app.settings import Settings

TOKEN = "bench-operator-token-0123456789abcdef"


def _request(headers: dict[str, str]) -> Request:
    return Request({"type": "http", "method": "GET", "path": "/",
                    "headers": [(k.lower().encode(), v.encode()) for k, v in headers.items()]})


def check_cost(n_keys: int, number: int = 20_000) -> tuple[float, float]:
    keys = [f"bench-client-key-{i:05d}-abcdefghij" for i in range(n_keys)]
    policy = AccessPolicy.from_settings(Settings(api_keys=",".join(keys), admin_token=TOKEN))
    client, admin = _request({"X-API-Key": keys[-1]}), _request({"Authorization": f"Bearer {TOKEN}"})
    t_client = min(timeit.repeat(lambda: policy.check_client(client), number=number, repeat=3)) / number
    t_admin = min(timeit.repeat(lambda: policy.check_admin(admin), number=number, repeat=3)) / number
    return t_client * 1e6, t_admin * 1e6


class _Service:
    def models(self) -> list:
        return []


async def asgi_cost(settings: dict, headers: dict[str, str], requests: int) -> float:
    app = create_app(Settings(**settings))
    app.state.service = _Service()  # no lifespan: nothing is loaded, the route answers from the stub
    async with httpx.AsyncClient(transport=httpx.ASGITransport(app=app), base_url="http://bench") as client:
        for _ in range(200):
            await client.get("/v1/models", headers=headers)
        rounds = []
        for _ in range(5):
            t0 = time.perf_counter()
            for _ in range(requests):
                r = await client.get("/v1/models", headers=headers)
            rounds.append((time.perf_counter() - t0) / requests)
        assert r.status_code == 200, r.text
    return min(rounds) * 1e6


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--keys", type=int, nargs="+", default=[1, 3, 100])
    ap.add_argument("--requests", type=int, default=2000)
    args = ap.parse_args()
    print(f"load average {os.getloadavg()[0]:.1f} ({os.cpu_count()} CPUs)")
    for n in args.keys:
        c, a = check_cost(n)
        print(f"check_client, valid key among {n:>3}: {c:6.1f} us   check_admin: {a:5.1f} us")
    key = "bench-client-key-abcdefghij"
    open_us = asyncio.run(asgi_cost({}, {}, args.requests))
    keyed_us = asyncio.run(asgi_cost({"api_keys": key}, {"X-API-Key": key}, args.requests))
    print(f"GET /v1/models through the ASGI app: no keys {open_us:.0f} us, with a key {keyed_us:.0f} us "
          f"(+{keyed_us - open_us:.0f} us)")


if __name__ == "__main__":
    main()
