"""Structure check of docker/compose.yaml (no container engine on the CI machine).

Usage: check_compose.py COMPOSE_FILE KNOWN_ENV_KEY...
Exits non-zero with one line per problem.
"""
import sys

import yaml


def main():
    path, known = sys.argv[1], set(sys.argv[2:])
    doc = yaml.safe_load(open(path))
    problems = []
    services = doc.get("services") or {}
    volumes = set((doc.get("volumes") or {}).keys())
    caltag = {n: s for n, s in services.items() if n.startswith("caltag")}
    if len(caltag) < 2:
        problems.append(f"expected at least two caltag replicas, found {sorted(caltag)}")
    pg = [n for n, s in services.items() if str(s.get("image", "")).startswith("postgres:")]
    zr = [n for n, s in services.items() if str(s.get("image", "")).startswith("eclipse/zenoh:")]
    if len(pg) != 1:
        problems.append(f"expected one postgres service, found {pg}")
    if len(zr) != 1:
        problems.append(f"expected one eclipse/zenoh router, found {zr}")
    for name, s in services.items():
        if "image" not in s and "build" not in s:
            problems.append(f"{name}: neither image nor build")
        if s.get("restart") not in ("always", "unless-stopped", "on-failure"):
            problems.append(f"{name}: no restart policy")
        deps = s.get("depends_on") or {}
        for d in deps:
            if d not in services:
                problems.append(f"{name}: depends on unknown service {d}")
        for v in s.get("volumes") or []:
            src = str(v).split(":")[0]
            if not src.startswith((".", "/")) and src not in volumes:
                problems.append(f"{name}: volume {src} is not declared under volumes")
        for p in s.get("ports") or []:
            parts = str(p).split(":")
            if not all(x.isdigit() for x in parts[-2:]) and not parts[-1].isdigit():
                problems.append(f"{name}: port mapping {p} is malformed")
    for name, s in caltag.items():
        env = s.get("environment") or {}
        if isinstance(env, list):
            env = dict(e.split("=", 1) for e in env)
        for k in env:
            if k.startswith("CALTAG_") and k not in known:
                problems.append(f"{name}: {k} is not a caltag config variable")
        url = str(env.get("CALTAG_DATABASE_URL", ""))
        if not url.startswith("postgres://") or (pg and f"@{pg[0]}:" not in url):
            problems.append(f"{name}: CALTAG_DATABASE_URL must point at the postgres service")
        if "/var/lib/caltag" not in " ".join(map(str, s.get("volumes") or [])):
            problems.append(f"{name}: no volume for /var/lib/caltag (durable state)")
        if pg and pg[0] not in (s.get("depends_on") or {}):
            problems.append(f"{name}: does not wait for {pg[0]}")
        if str(env.get("CALTAG_ZENOH", "true")).lower() != "false" and zr:
            if env.get("CALTAG_ZENOH_MODE") != "client":
                problems.append(f"{name}: Zenoh on but CALTAG_ZENOH_MODE is not client")
            if f"/{zr[0]}:" not in str(env.get("CALTAG_ZENOH_CONNECT", "")):
                problems.append(f"{name}: CALTAG_ZENOH_CONNECT does not name the {zr[0]} router")
    if pg and "healthcheck" not in services[pg[0]]:
        problems.append("postgres: no healthcheck for the replicas to wait on")
    for p in problems:
        print(p)
    sys.exit(1 if problems else 0)


if __name__ == "__main__":
    main()
