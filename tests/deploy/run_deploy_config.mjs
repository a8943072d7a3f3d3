// ctest `deploy.runtime_config`: the real `flexistickers serve` accepts the configuration each
// deployment file gives it, and deploy/healthcheck.sh (the image's HEALTHCHECK) tells it up from down.
//
//   node tests/deploy/run_deploy_config.mjs SOURCE_DIR FLEXISTICKERS
//
// For each of the Kubernetes ConfigMap, the Dockerfile's ENV and the systemd unit's Environment=,
// it starts the executable with exactly that environment (nothing else FLEXI_* inherited), except
// for what must differ on a test machine: FLEXI_HOST=127.0.0.1, a free FLEXI_PORT, FLEXI_DATA in a
// temporary directory and FLEXI_NO_DEMO=1 (no demo painting: the values are what is tested). Then:
// it must be serving within 60 s; the health check script must pass for /healthz and /readyz and
// fail for a missing path; after SIGTERM it must exit 0 within the drain time plus margin, and the
// health check must then fail. Exit 77 without the npm packages (npm ci --prefix tests/deploy).
import { spawn, spawnSync } from "node:child_process";
import fs from "node:fs";
import net from "node:net";
import os from "node:os";
import path from "node:path";

const [srcArg, binArg] = process.argv.slice(2);
if (!srcArg || !binArg) {
  console.error("usage: run_deploy_config.mjs SOURCE_DIR FLEXISTICKERS");
  process.exit(2);
}
const src = path.resolve(srcArg), bin = path.resolve(binArg);
let YAML, DockerfileParser;
try {
  YAML = await import("yaml");
  ({ DockerfileParser } = await import("dockerfile-ast"));
} catch (e) {
  console.log(`SKIP: the npm packages of tests/deploy are missing (npm ci --prefix tests/deploy): ${e.message}`);
  process.exit(77);
}
const read = (rel) => fs.readFileSync(path.join(src, rel), "utf8");
const healthcheck = path.join(src, "deploy/healthcheck.sh");
const drainS = Number(read("server/transport/server.h").match(/drain_timeout\{([0-9']+)\}/)[1].replaceAll("'", "")) / 1000;

// ---- The environment each deployment file sets --------------------------------------------------
function k8sEnv() {
  const env = {};
  for (const f of ["configmap.yaml", "statefulset.yaml"])
    for (const doc of YAML.parseAllDocuments(read(`deploy/kubernetes/${f}`))) {
      const o = doc.toJS();
      if (o?.kind === "ConfigMap") Object.assign(env, o.data);
      for (const c of o?.spec?.template?.spec?.containers ?? [])
        for (const e of c.env ?? []) if (e.value !== undefined) env[e.name] = e.value;
    }
  return env;
}
function dockerEnv() {
  const env = {};
  const ins = DockerfileParser.parse(read("deploy/Dockerfile")).getInstructions();
  const lastFrom = ins.map((i) => i.getKeyword()).lastIndexOf("FROM");
  for (const i of ins.slice(lastFrom)) if (i.getKeyword() === "ENV") for (const p of i.getProperties()) env[p.getName()] = p.getValue();
  return env;
}
function systemdEnv(tmp) {
  const env = {};
  for (const line of read("deploy/systemd/flexistickers.service").split("\n")) {
    const m = /^Environment=(.*)$/.exec(line.trim());
    if (!m) continue;
    for (const kv of m[1].matchAll(/"([^"=]+)=([^"]*)"|([^\s"=]+)=(\S*)/g)) env[kv[1] ?? kv[3]] = kv[2] ?? kv[4];
  }
  // The specifiers systemd expands: %S state, %C cache directory roots.
  for (const [k, v] of Object.entries(env)) env[k] = v.replaceAll("%S", path.join(tmp, "state")).replaceAll("%C", path.join(tmp, "cache"));
  return env;
}

const freePort = () =>
  new Promise((resolve, reject) => {
    const s = net.createServer();
    s.once("error", reject);
    s.listen(0, "127.0.0.1", () => {
      const { port } = s.address();
      s.close(() => resolve(port));
    });
  });
const probe = (env, p) => spawnSync("bash", [healthcheck, p], { env, encoding: "utf8", timeout: 15000 }).status;

let passed = 0, failed = 0;
async function run(name, deployEnv) {
  const problems = [];
  const tmp = fs.mkdtempSync(path.join(os.tmpdir(), "flexi-deploy-"));
  const env = Object.fromEntries(Object.entries(process.env).filter(([k]) => !k.startsWith("FLEXI_")));
  Object.assign(env, typeof deployEnv === "function" ? deployEnv(tmp) : deployEnv);
  const port = await freePort();
  Object.assign(env, { FLEXI_HOST: "127.0.0.1", FLEXI_PORT: String(port), FLEXI_DATA: path.join(tmp, "data"), FLEXI_NO_DEMO: "1" });
  if (env.XDG_CACHE_HOME) env.XDG_CACHE_HOME = path.join(tmp, "xdg-cache");
  const child = spawn(bin, ["serve"], { env, stdio: ["ignore", "ignore", "pipe"] });
  let stderr = "";
  child.stderr.on("data", (d) => (stderr += d));
  let gone = null;
  const exited = new Promise((resolve) => child.on("exit", (code, signal) => resolve((gone = { code, signal }))));
  const serving = await Promise.race([
    new Promise((resolve) => {
      const t = setInterval(() => stderr.includes("serving on") && (clearInterval(t), resolve(true)), 50);
    }),
    exited.then(() => false),
    new Promise((resolve) => setTimeout(() => resolve(false), 60000)),
  ]);
  if (!serving && gone) problems.push(`exited (${gone.code ?? gone.signal}) before serving; stderr:\n${stderr}`);
  else if (!serving) problems.push(`not serving within 60 s; stderr:\n${stderr}`);
  else {
    if (probe(env, "/healthz") !== 0) problems.push("healthcheck.sh /healthz failed on a running server");
    if (probe(env, "/readyz") !== 0) problems.push("healthcheck.sh /readyz failed on a running server");
    if (probe(env, "/no-such-path") === 0) problems.push("healthcheck.sh passed for a 404");
    const t0 = Date.now();
    child.kill("SIGTERM");
    const end = await Promise.race([exited, new Promise((r) => setTimeout(() => r(null), (drainS + 5) * 1000))]);
    if (!end) problems.push(`still running ${drainS + 5} s after SIGTERM`);
    else if (end.code !== 0) problems.push(`exit ${end.code ?? end.signal} after SIGTERM (expected 0); stderr:\n${stderr}`);
    else if (probe(env, "/healthz") === 0) problems.push("healthcheck.sh passed after the server stopped");
    if (end) console.log(`        (${name}: stopped ${Date.now() - t0} ms after SIGTERM)`);
  }
  if (child.exitCode === null && child.signalCode === null) child.kill("SIGKILL");
  fs.rmSync(tmp, { recursive: true, force: true });
  if (problems.length) {
    failed++;
    console.log(`FAIL: ${name}`);
    for (const p of problems) console.log(`        - ${p.replaceAll("\n", "\n          ")}`);
  } else {
    passed++;
    console.log(`ok:   ${name}`);
  }
}

await run("kubernetes ConfigMap + container env: accepted by flexistickers serve", k8sEnv());
await run("Dockerfile ENV: accepted by flexistickers serve", dockerEnv());
await run("systemd Environment=: accepted by flexistickers serve", systemdEnv);
console.log(`${passed} passed, ${failed} failed`);
process.exit(failed ? 1 : 0);
