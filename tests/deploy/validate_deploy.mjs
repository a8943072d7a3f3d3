// ctest `deploy.manifests`: static checks of deploy/ (deploy/README.md, "What the tests check").
//
//   node tests/deploy/validate_deploy.mjs SOURCE_DIR
//
// - Kubernetes (deploy/kubernetes): every YAML document parses (no duplicate keys), validates
//   against the API's JSON schemas (npm kubernetes-models), and has no field the API does not know
//   (strict, as `kubectl apply --validate=strict`: walked against the models' type declarations);
//   then this project's invariants: one replica of a StatefulSet with a PersistentVolumeClaim
//   template mounted at FLEXI_DATA, readiness on /readyz and liveness on /healthz, a preStop
//   sleep and a grace period longer than preStop plus the server's drain timeout (read from
//   server/transport/server.h), resource requests, Services that select the pods on a port the
//   container has, and every flag of `flexistickers serve` set as an environment variable.
// - Dockerfile (deploy/Dockerfile): no linter diagnostics (npm dockerfile-utils); the build stage
//   runs only the README's scripts (tools/install_deps.sh, then tools/package.sh, whose build steps
//   are tools/serve.sh's), the runtime stage installs the .deb CPack names, runs as a non-root
//   user, declares the data volume, exposes the port, checks /healthz, stops with SIGTERM.
// - systemd (deploy/systemd): the unit's ExecStart is the .deb's executable, it is hardened
//   (DynamicUser or User, ProtectSystem, StateDirectory = FLEXI_DATA), its stop timeout exceeds the
//   drain, and its environment file lists every flag. (`systemd-analyze verify` itself is
//   tests/deploy/systemd_verify.sh, ctest `deploy.systemd_verify`.)
// - Every FLEXI_* name anywhere in deploy/ is one that cli/main.cpp gives a flag (envname).
// - deploy/README.md names every file of deploy/.
//
// Exit 0: all passed; 1: a check failed (each failure says what and where); 77: the npm packages
// are not installed (npm ci --prefix tests/deploy), so ctest reports a skip.
import { spawnSync } from "node:child_process";
import fs from "node:fs";
import os from "node:os";
import path from "node:path";
import { fileURLToPath } from "node:url";

const here = path.dirname(fileURLToPath(import.meta.url));
const src = path.resolve(process.argv[2] ?? path.join(here, "..", ".."));

let YAML, DockerfileParser, lintDockerfile;
try {
  YAML = await import("yaml");
  ({ DockerfileParser } = await import("dockerfile-ast"));
  ({ validate: lintDockerfile } = await import("dockerfile-utils"));
  await import("kubernetes-models/v1");
} catch (e) {
  console.log(`SKIP: the npm packages of tests/deploy are missing (npm ci --prefix tests/deploy): ${e.message}`);
  process.exit(77);
}

const read = (rel) => fs.readFileSync(path.join(src, rel), "utf8");
const exists = (rel) => fs.existsSync(path.join(src, rel));

let passed = 0;
const failures = [];
/** Runs one named check; `fn` returns (or pushes into its argument) the problems found. */
async function check(name, fn) {
  const problems = [];
  try {
    const r = await fn(problems);
    if (Array.isArray(r) && r !== problems) problems.push(...r);
  } catch (e) {
    problems.push(`threw: ${e.stack ?? e}`);
  }
  if (problems.length === 0) {
    passed++;
    console.log(`ok:   ${name}`);
  } else {
    failures.push(name);
    console.log(`FAIL: ${name}`);
    for (const p of problems) console.log(`        - ${p}`);
  }
}

// ---- What the sources say ------------------------------------------------------------------------

// The environment variable of every `flexistickers serve` flag: CLI11's envname("FLEXI_...").
const mainCpp = read("cli/main.cpp");
const FLAG_ENVS = new Set([...mainCpp.matchAll(/envname\("(FLEXI_[A-Z0-9_]+)"\)/g)].map((m) => m[1]));
// Variables deploy/ may set that are not flags: Mesa's shader cache location (the EGL renderer).
const OTHER_ENVS = new Set(["XDG_CACHE_HOME"]);
// stop(): how long in-flight answers and WebSocket closes may take (ServerOptions::drain_timeout).
const serverH = read("server/transport/server.h");
const drainMatch = serverH.match(/drain_timeout\{([0-9']+)\}/);
const DRAIN_S = drainMatch ? Number(drainMatch[1].replaceAll("'", "")) / 1000 : NaN;
// Slack after the drain: the forced close (1 s) and the handlers still running, then exit.
const STOP_MARGIN_S = 5;
// Where the .deb puts the executable: CPACK_PACKAGING_INSTALL_PREFIX + bin (cli/CMakeLists.txt).
const topCmake = read("CMakeLists.txt");
const PREFIX = topCmake.match(/set\(CPACK_PACKAGING_INSTALL_PREFIX\s+(\S+)\)/)?.[1];
const CPACK_NAME = topCmake.match(/set\(CPACK_PACKAGE_NAME\s+(\S+)\)/)?.[1];
const BINARY = `${PREFIX}/bin/flexistickers`;

await check("sources: flag variables, drain timeout and install prefix found", (p) => {
  if (FLAG_ENVS.size < 10) p.push(`only ${FLAG_ENVS.size} envname("FLEXI_...") in cli/main.cpp`);
  if (!Number.isFinite(DRAIN_S) || DRAIN_S <= 0) p.push("no drain_timeout{N} in server/transport/server.h");
  if (!PREFIX || !CPACK_NAME) p.push("no CPACK_PACKAGING_INSTALL_PREFIX / CPACK_PACKAGE_NAME in CMakeLists.txt");
  if (!/install\(TARGETS flexistickers RUNTIME DESTINATION \$\{CMAKE_INSTALL_BINDIR\}\)/.test(read("cli/CMakeLists.txt")))
    p.push("cli/CMakeLists.txt no longer installs flexistickers into CMAKE_INSTALL_BINDIR (bin)");
});

/** Problems with a set of environment variable names (FLEXI_* must be flags; others listed). */
function envNameProblems(names, where) {
  const p = [];
  for (const n of names) {
    if (n.startsWith("FLEXI_")) {
      if (!FLAG_ENVS.has(n)) p.push(`${where}: ${n} is no flag's variable (cli/main.cpp envname)`);
    } else if (!OTHER_ENVS.has(n)) {
      p.push(`${where}: ${n} is neither a FLEXI_* flag variable nor one of ${[...OTHER_ENVS].join(", ")}`);
    }
  }
  return p;
}
const missingFlags = (names) => [...FLAG_ENVS].filter((n) => !names.has(n));

// ---- The Dockerfile, parsed (dockerfile-ast) -----------------------------------------------------

const DOCKERFILE = "deploy/Dockerfile";
const dockerText = exists(DOCKERFILE) ? read(DOCKERFILE) : "";
const dockerfile = DockerfileParser.parse(dockerText);
const instructions = dockerfile.getInstructions();
const froms = instructions.map((ins, i) => [ins, i]).filter(([ins]) => ins.getKeyword() === "FROM");
/** The instructions of stage k (0-based). */
const stage = (k) => {
  if (k < 0 || k >= froms.length) return [];
  const begin = froms[k][1] + 1;
  const end = k + 1 < froms.length ? froms[k + 1][1] : instructions.length;
  return instructions.slice(begin, end);
};
const runtime = stage(froms.length - 1);
const inStage = (st, kw) => st.filter((i) => i.getKeyword() === kw);
const argsOf = (i) => (i.getArgumentsContent() ?? "").trim();
const jsonArgs = (i) => {
  try {
    return JSON.parse(argsOf(i));
  } catch {
    return null;
  }
};
function dockerEnv(st) {
  const env = new Map();
  for (const i of inStage(st, "ENV")) for (const pr of i.getProperties()) env.set(pr.getName(), pr.getValue());
  return env;
}
function dockerUser() {
  const u = inStage(runtime, "USER").at(-1);
  return u ? argsOf(u) : null;
}

// ---- Kubernetes --------------------------------------------------------------------------------

const K8S_DIR = "deploy/kubernetes";
const k8sFiles = fs.existsSync(path.join(src, K8S_DIR))
  ? fs.readdirSync(path.join(src, K8S_DIR)).filter((f) => /\.ya?ml$/.test(f)).sort()
  : [];
const objects = []; // { file, index, obj }
let kustomization = null;

await check(`${K8S_DIR}: every file parses as YAML`, (p) => {
  if (k8sFiles.length === 0) p.push("no YAML files");
  for (const f of k8sFiles) {
    const docs = YAML.parseAllDocuments(read(`${K8S_DIR}/${f}`), { uniqueKeys: true, strict: true });
    docs.forEach((d, i) => {
      for (const e of [...d.errors, ...d.warnings]) p.push(`${f} document ${i + 1}: ${e.message}`);
      const obj = d.toJS();
      if (obj == null) return;
      if (obj.kind === "Kustomization") kustomization = { file: f, obj };
      else objects.push({ file: f, index: i, obj });
    });
  }
});

await check(`${K8S_DIR}/kustomization.yaml lists exactly the manifests`, (p) => {
  if (!kustomization) return p.push("no kustomization.yaml (kind Kustomization)");
  const k = kustomization.obj;
  if (k.apiVersion !== "kustomize.config.k8s.io/v1beta1") p.push(`apiVersion ${k.apiVersion}`);
  const listed = [...(k.resources ?? [])].sort();
  const manifests = k8sFiles.filter((f) => f !== kustomization.file);
  if (JSON.stringify(listed) !== JSON.stringify(manifests))
    p.push(`resources ${JSON.stringify(listed)} but the folder has ${JSON.stringify(manifests)}`);
  const images = new Set(
    objects.flatMap(({ obj }) => (obj.spec?.template?.spec?.containers ?? []).map((c) => c.image.split(":")[0])),
  );
  for (const img of k.images ?? []) if (!images.has(img.name)) p.push(`images: ${img.name} is no container's image`);
});

// Strict fields: the models' TypeScript declarations list every property each API type has.
const modelsDir = path.join(here, "node_modules", "kubernetes-models");
const modulesDir = path.join(here, "node_modules");
const typeCache = new Map();
/** The properties of the interface declared in a .d.ts file: name -> type descriptor; null if none. */
function loadType(file) {
  if (typeCache.has(file)) return typeCache.get(file);
  typeCache.set(file, null);
  const text = fs.readFileSync(file, "utf8").replace(/\/\*[\s\S]*?\*\//g, "");
  const imports = new Map();
  for (const m of text.matchAll(/import \{ (\w+) \} from "([^"]+)";/g)) imports.set(m[1], m[2]);
  const start = text.search(/export interface \w+[^{]*\{/);
  if (start < 0) return null; // a type alias (IntOrString, Quantity, ...): a scalar
  const props = parseProps(text.slice(text.indexOf("{", start) + 1), imports, path.dirname(file));
  const t = props.size ? props : null;
  typeCache.set(file, t);
  return t;
}
/** `"name"?: TYPE;` members at depth 0 of an interface or object type body, up to its `}`. */
function parseProps(body, imports, dir) {
  const props = new Map();
  let i = 0;
  while (i < body.length) {
    if (body[i] === "}") break;
    const m = /^\s*"([^"]+)"\??: /.exec(body.slice(i));
    if (!m) {
      i++;
      continue;
    }
    i += m[0].length;
    let j = i, d = 0;
    for (; j < body.length; j++) {
      const c = body[j];
      if ("{<(".includes(c)) d++;
      else if ("}>)".includes(c)) d--;
      else if (c === ";" && d === 0) break;
    }
    props.set(m[1], describe(body.slice(i, j).trim(), imports, dir));
    i = j + 1;
  }
  return props;
}
function describe(type, imports, dir) {
  let m;
  if ((m = /^Array<(.+)>$/s.exec(type))) return { array: describe(m[1].trim(), imports, dir) };
  if ((m = /^\{\s*\[key: string\]: (.+?);?\s*\}$/s.exec(type))) return { map: describe(m[1].trim(), imports, dir) };
  if (/^\{\s*"/.test(type)) {
    // An inline object type (older models write some nested types out in place).
    const props = parseProps(type.slice(1), imports, dir);
    return props.size ? { props } : {};
  }
  if (imports.has(type)) {
    const spec = imports.get(type).replace(/\.js$/, "");
    const file = spec.startsWith(".") ? path.join(dir, `${spec}.d.ts`) : path.join(modulesDir, `${spec}.d.ts`);
    return { file };
  }
  return {}; // a scalar, a union of literals, a free-form value
}
function strictFields(value, desc, at, p) {
  if (value == null || typeof value !== "object") return;
  if (desc.array) return Array.isArray(value) && value.forEach((v, k) => strictFields(v, desc.array, `${at}[${k}]`, p));
  if (desc.map) return Object.entries(value).forEach(([k, v]) => strictFields(v, desc.map, `${at}.${k}`, p));
  if (!desc.file && !desc.props) return;
  const props = desc.props ?? (fs.existsSync(desc.file) ? loadType(desc.file) : null);
  if (!props) return;
  const typeName = desc.file ? path.basename(desc.file, ".d.ts") : "its type";
  for (const [k, v] of Object.entries(value)) {
    if (!props.has(k)) p.push(`${at}.${k}: unknown field (${typeName} has no "${k}")`);
    else strictFields(v, props.get(k), `${at}.${k}`, p);
  }
}

// Each object against the Kubernetes API schemas (kubernetes-models) with no unknown field
// (strictFields), and named; problems into p.
async function checkApiObjects(objects, p) {
  if (objects.length === 0) p.push("no objects");
  for (const { file, index, obj } of objects) {
    const where = `${file}#${index + 1} ${obj.kind}/${obj.metadata?.name}`;
    if (typeof obj.apiVersion !== "string" || typeof obj.kind !== "string") {
      p.push(`${where}: no apiVersion/kind`);
      continue;
    }
    let Model;
    try {
      Model = (await import(`kubernetes-models/${obj.apiVersion}`))[obj.kind];
    } catch {
      Model = undefined;
    }
    if (!Model) {
      p.push(`${where}: ${obj.apiVersion} ${obj.kind} is no Kubernetes API type`);
      continue;
    }
    try {
      new Model(obj).validate();
    } catch (e) {
      p.push(`${where}: ${e.message}`);
    }
    strictFields(obj, { file: path.join(modelsDir, obj.apiVersion, `${obj.kind}.d.ts`) }, where, p);
    if (!obj.metadata?.name) p.push(`${where}: no metadata.name`);
  }
}

await check(`${K8S_DIR}: every object validates against the Kubernetes API schemas (kubernetes-models)`, async (p) => {
  await checkApiObjects(objects, p);
});

await check("the strict field check reaches deep into a StatefulSet (the models' declarations still parse)", (p) => {
  // Unknown fields planted at depth: each must be found, or the walk above silently checks less.
  const planted = {
    apiVersion: "apps/v1",
    kind: "StatefulSet",
    metadata: { name: "x", labelz: {} },
    spec: {
      template: { spec: { containers: [{ name: "c", securityContext: { capabilities: { dropp: [] } },
        readinessProbe: { httpGet: { pathh: "/" } }, env: [{ name: "A", valueFrom: { secretKeyRef: { keyy: "k" } } }] }] } },
      volumeClaimTemplates: [{ spec: { resources: { requestz: {} } } }],
    },
  };
  const found = [];
  strictFields(planted, { file: path.join(modelsDir, "apps/v1/StatefulSet.d.ts") }, "planted", found);
  for (const f of ["labelz", "dropp", "pathh", "keyy", "requestz"])
    if (!found.some((x) => x.includes(`.${f}: unknown field`))) p.push(`a planted unknown field "${f}" went unnoticed`);
});

const byKind = (kind) => objects.filter(({ obj }) => obj.kind === kind).map(({ obj }) => obj);
const sts = byKind("StatefulSet");
const services = byKind("Service");
const configMaps = byKind("ConfigMap");
const podSpec = sts[0]?.spec?.template?.spec ?? {};
const container = podSpec.containers?.[0] ?? {};
const podLabels = sts[0]?.spec?.template?.metadata?.labels ?? {};
const subset = (a, b) => Object.keys(a ?? {}).length > 0 && Object.entries(a).every(([k, v]) => b?.[k] === v);

// The container's environment: the ConfigMaps it loads (envFrom) and its own env entries.
const envFromCm = new Map(); // name -> value
const envOwn = new Map(); // name -> env entry
for (const ef of container.envFrom ?? []) {
  const cm = configMaps.find((c) => c.metadata?.name === ef.configMapRef?.name);
  for (const [k, v] of Object.entries(cm?.data ?? {})) envFromCm.set((ef.prefix ?? "") + k, v);
}
for (const e of container.env ?? []) envOwn.set(e.name, e);
const envValue = (n) => (envOwn.has(n) ? envOwn.get(n).value : envFromCm.get(n));

await check("kubernetes: one replica of one StatefulSet whose selector matches its pods", (p) => {
  if (sts.length !== 1) return p.push(`${sts.length} StatefulSets, expected 1`);
  const s = sts[0].spec;
  if (s.replicas !== 1) p.push(`replicas ${s.replicas}: the SQLite store and the live sessions are in one process`);
  if (!subset(s.selector?.matchLabels, podLabels)) p.push("spec.selector.matchLabels do not match the pod template's labels");
  if ((podSpec.containers ?? []).length !== 1) p.push(`${(podSpec.containers ?? []).length} containers, expected 1`);
  if (s.updateStrategy?.type === "OnDelete") p.push("updateStrategy OnDelete: a new image would never roll out");
});

await check("kubernetes: the store is a PersistentVolumeClaim template mounted at FLEXI_DATA", (p) => {
  const claims = sts[0]?.spec?.volumeClaimTemplates ?? [];
  const data = envValue("FLEXI_DATA");
  const mount = (container.volumeMounts ?? []).find((m) => m.mountPath === data);
  if (!data) return p.push("FLEXI_DATA is not set");
  if (!mount) return p.push(`no volumeMount at FLEXI_DATA=${data}`);
  const claim = claims.find((c) => c.metadata?.name === mount.name);
  if (!claim) p.push(`the volume at ${data} (${mount.name}) is not a volumeClaimTemplate`);
  else {
    if (!claim.spec?.resources?.requests?.storage) p.push(`claim ${mount.name} requests no storage`);
    if (!(claim.spec?.accessModes ?? []).includes("ReadWriteOnce"))
      p.push(`claim ${mount.name} is not ReadWriteOnce (one writer: one SQLite store)`);
  }
  if (mount?.readOnly) p.push(`${data} is mounted read-only`);
  const known = new Set([...claims.map((c) => c.metadata?.name), ...(podSpec.volumes ?? []).map((v) => v.name)]);
  for (const m of container.volumeMounts ?? []) if (!known.has(m.name)) p.push(`volumeMount ${m.name} has no volume`);
  if (container.securityContext?.readOnlyRootFilesystem && !(container.volumeMounts ?? []).some((m) => m.mountPath === "/tmp"))
    p.push("read-only root filesystem without a /tmp volume (image decoding and the OBJ export write there)");
});

/** The TCP port a probe or a Service's targetPort names (a container port name or a number). */
function containerPort(ref) {
  const ports = container.ports ?? [];
  const found = typeof ref === "string" ? ports.find((x) => x.name === ref) : ports.find((x) => x.containerPort === ref);
  return found?.containerPort;
}

await check("kubernetes: readiness on /readyz, liveness (and startup) on /healthz, on the server's port", (p) => {
  const port = Number(envValue("FLEXI_PORT"));
  const probe = (name, pathWanted, required) => {
    const pr = container[name];
    if (!pr) return required && p.push(`no ${name}`);
    if (pr.httpGet?.path !== pathWanted) p.push(`${name} is not an HTTP GET of ${pathWanted} (${JSON.stringify(pr.httpGet ?? pr)})`);
    const cp = containerPort(pr.httpGet?.port);
    if (cp === undefined) p.push(`${name}: port ${pr.httpGet?.port} is no container port`);
    else if (Number(cp) !== port) p.push(`${name}: port ${cp} but FLEXI_PORT=${port}`);
  };
  probe("readinessProbe", "/readyz", true);
  probe("livenessProbe", "/healthz", true);
  probe("startupProbe", "/healthz", false);
  if (!containerPort(port)) p.push(`FLEXI_PORT=${port} is not a containerPort`);
  if (!["0.0.0.0", "::"].includes(envValue("FLEXI_HOST")))
    p.push(`FLEXI_HOST=${envValue("FLEXI_HOST")}: the kubelet probes the pod IP, so listen on 0.0.0.0 or ::`);
});

/** Seconds a preStop handler waits: exec ["sleep", N] (or sh -c "sleep N") or the sleep action. */
function preStopSeconds(h) {
  if (h?.sleep?.seconds !== undefined) return Number(h.sleep.seconds);
  const cmd = (h?.exec?.command ?? []).join(" ");
  const m = /^(?:\/bin\/|\/usr\/bin\/)?(?:sh -c )?sleep (\d+)$/.exec(cmd);
  return m ? Number(m[1]) : NaN;
}

await check(`kubernetes: preStop sleep, then SIGTERM drains within the grace period (drain ${DRAIN_S} s)`, (p) => {
  const pre = preStopSeconds(container.lifecycle?.preStop);
  if (!(pre > 0)) p.push(`no preStop sleep (${JSON.stringify(container.lifecycle?.preStop)}): endpoints must go before SIGTERM`);
  const grace = podSpec.terminationGracePeriodSeconds ?? 30;
  const need = (pre > 0 ? pre : 0) + DRAIN_S + STOP_MARGIN_S;
  if (!(grace >= need)) p.push(`terminationGracePeriodSeconds ${grace} < preStop ${pre} + drain ${DRAIN_S} + ${STOP_MARGIN_S}`);
  const ready = container.readinessProbe ?? {};
  if ((ready.periodSeconds ?? 10) * (ready.failureThreshold ?? 3) > (pre > 0 ? pre : 0) + DRAIN_S)
    p.push("readiness takes longer to fail than preStop + drain: a draining pod would still look ready");
});

await check("kubernetes: resource requests (cpu, memory) and a memory limit", (p) => {
  const r = container.resources ?? {};
  if (!r.requests?.cpu) p.push("no cpu request");
  if (!r.requests?.memory) p.push("no memory request");
  if (!r.limits?.memory) p.push("no memory limit");
});

await check("kubernetes: non-root, no privilege escalation, same user as the image", (p) => {
  const sc = { ...(podSpec.securityContext ?? {}), ...(container.securityContext ?? {}) };
  if (sc.runAsNonRoot !== true) p.push("runAsNonRoot is not true");
  if (!(sc.runAsUser > 0)) p.push(`runAsUser ${sc.runAsUser}`);
  if (sc.allowPrivilegeEscalation !== false) p.push("allowPrivilegeEscalation is not false");
  if (podSpec.securityContext?.fsGroup === undefined) p.push("no fsGroup: the claim may not be writable by the user");
  const user = dockerUser();
  if (user && String(sc.runAsUser) !== user.split(":")[0]) p.push(`runAsUser ${sc.runAsUser} but the Dockerfile's USER is ${user}`);
});

await check("kubernetes: Services select the pods, on a port the container has; the headless one governs", (p) => {
  if (services.length === 0) p.push("no Service");
  for (const s of services) {
    const n = s.metadata?.name;
    if (!subset(s.spec?.selector, podLabels)) p.push(`Service ${n}: selector ${JSON.stringify(s.spec?.selector)} selects no pod`);
    for (const port of s.spec?.ports ?? []) {
      const target = port.targetPort ?? port.port;
      if (containerPort(target) === undefined) p.push(`Service ${n}: targetPort ${target} is no container port`);
    }
  }
  const gov = services.find((s) => s.metadata?.name === sts[0]?.spec?.serviceName);
  if (!gov) p.push(`serviceName ${sts[0]?.spec?.serviceName} is no Service here`);
  else if (gov.spec?.clusterIP !== "None") p.push(`serviceName ${gov.metadata.name} is not headless (clusterIP: None)`);
  if (!services.some((s) => s.spec?.clusterIP !== "None")) p.push("no Service with a cluster IP for clients");
});

await check("kubernetes: every flag as an environment variable, all known, the token from a Secret", (p) => {
  for (const ef of container.envFrom ?? [])
    if (ef.configMapRef && !configMaps.some((c) => c.metadata?.name === ef.configMapRef.name))
      p.push(`envFrom: ConfigMap ${ef.configMapRef.name} is not in ${K8S_DIR}`);
  for (const c of configMaps) p.push(...envNameProblems(Object.keys(c.data ?? {}), `ConfigMap ${c.metadata?.name}`));
  p.push(...envNameProblems(envOwn.keys(), "container env"));
  for (const n of envOwn.keys()) if (envFromCm.has(n)) p.push(`${n} is both in the ConfigMap and in env (env wins): keep one`);
  const all = new Set([...envFromCm.keys(), ...envOwn.keys()]);
  const missing = missingFlags(all);
  if (missing.length) p.push(`flags not set in the ConfigMap or env (add them, "" for the default): ${missing.join(", ")}`);
  if (envFromCm.has("FLEXI_TOKEN")) p.push("FLEXI_TOKEN is in a ConfigMap: it is a secret");
  const tok = envOwn.get("FLEXI_TOKEN");
  if (tok && !tok.valueFrom?.secretKeyRef) p.push("FLEXI_TOKEN is not from a Secret (valueFrom.secretKeyRef)");
  if (container.command) p.push("container command set: the image's ENTRYPOINT is the server");
  const extra = (container.args ?? ["serve"]).filter((a) => a !== "serve");
  if (extra.length) p.push(`args ${JSON.stringify(extra)}: configure with the environment, not flags`);
  if (podSpec.enableServiceLinks !== false) p.push("enableServiceLinks is not false (Service variables in the environment)");
});

// ---- Dockerfile --------------------------------------------------------------------------------

await check(`${DOCKERFILE}: no linter diagnostics (dockerfile-utils)`, (p) => {
  if (!dockerText) return p.push("missing");
  for (const d of lintDockerfile(dockerText)) p.push(`line ${d.range.start.line + 1}: ${d.message}`);
});

await check(`${DOCKERFILE}: multi-stage, Debian 12 build stage and a slim Debian 12 runtime`, (p) => {
  if (froms.length !== 2) return p.push(`${froms.length} stages, expected 2 (build, runtime)`);
  const [b] = froms[0], [r] = froms[1];
  if (`${b.getImageName()}:${b.getImageTag()}` !== "debian:12") p.push(`build stage FROM ${argsOf(b)}, expected debian:12`);
  if (!b.getBuildStage()) p.push("the build stage has no name (FROM debian:12 AS build)");
  if (!["debian:12-slim", "debian:bookworm-slim"].includes(`${r.getImageName()}:${r.getImageTag()}`))
    p.push(`runtime stage FROM ${argsOf(r)}, expected debian:12-slim`);
});

const readme = exists("README.md") ? read("README.md") : "";
await check(`${DOCKERFILE}: the build stage runs the README's scripts: install_deps.sh, then package.sh`, (p) => {
  const build = stage(0);
  const runs = inStage(build, "RUN").map(argsOf);
  const scripts = [];
  for (const r of runs) {
    const m = /^bash (tools\/[\w.-]+\.sh)$/.exec(r);
    if (!m) p.push(`RUN ${r}: the build stage runs only the project's scripts (bash tools/NAME.sh)`);
    else scripts.push(m[1]);
  }
  if (JSON.stringify(scripts) !== JSON.stringify(["tools/install_deps.sh", "tools/package.sh"]))
    p.push(`scripts ${JSON.stringify(scripts)}, expected tools/install_deps.sh then tools/package.sh`);
  for (const s of scripts) {
    if (!exists(s)) p.push(`${s} does not exist`);
    if (!readme.includes(s)) p.push(`README.md does not mention ${s}`);
  }
  if (!readme.includes("bash tools/package.sh")) p.push("README.md no longer builds the package with `bash tools/package.sh`");
  // The packages layer copies what install_deps.sh runs (it calls node20.sh beside it).
  const firstRun = build.findIndex((i) => i.getKeyword() === "RUN");
  const copied = build
    .slice(0, firstRun)
    .filter((i) => i.getKeyword() === "COPY")
    .flatMap((i) => argsOf(i).split(/\s+/).slice(0, -1));
  const deps = exists("tools/install_deps.sh") ? read("tools/install_deps.sh") : "";
  const called = ["tools/install_deps.sh", ...[...deps.matchAll(/\$\(dirname "\$0"\)\/([\w.-]+\.sh)/g)].map((m) => `tools/${m[1]}`)];
  for (const c of called) if (!copied.includes(c) && !copied.includes(".")) p.push(`${c} is not copied before RUN bash tools/install_deps.sh`);
});

await check("tools/package.sh: the install, the editor and build steps of tools/serve.sh, then cpack", (p) => {
  const steps = (f) =>
    read(f)
      .split("\n")
      .map((l) => l.trim())
      .filter((l) => /^(bash tools\/|npm |cpack )/.test(l));
  const pkg = steps("tools/package.sh"), serve = steps("tools/serve.sh");
  for (const s of serve) if (!pkg.includes(s)) p.push(`tools/serve.sh runs \`${s}\` but tools/package.sh does not`);
  if (pkg[0] !== "bash tools/install_deps.sh") p.push("tools/package.sh does not start with bash tools/install_deps.sh");
  if (!pkg.some((l) => l.startsWith("cpack ") && /-G DEB/.test(l) && /-B build\b/.test(l)))
    p.push("tools/package.sh no longer makes the .deb in build/ (cpack -G DEB -B build)");
});

await check(`${DOCKERFILE}: the runtime stage installs the .deb, non-root, volume, port, health check, SIGTERM`, (p) => {
  const buildName = froms[0]?.[0].getBuildStage();
  const workdir = argsOf(inStage(stage(0), "WORKDIR").at(-1) ?? { getArgumentsContent: () => "/" });
  const debGlob = `${workdir}/build/${CPACK_NAME}_*.deb`;
  const copy = inStage(runtime, "COPY").find((i) => i.getFlags().some((f) => f.getName() === "from"));
  if (!copy) p.push("no COPY --from=<build stage> of the package");
  else {
    const from = copy.getFlags().find((f) => f.getName() === "from").getValue();
    const [srcPath, dest] = argsOf(copy).split(/\s+/);
    if (from !== buildName) p.push(`COPY --from=${from}, the build stage is ${buildName}`);
    if (srcPath !== debGlob) p.push(`COPY ${srcPath}: the package is ${debGlob}`);
    const installed = path.posix.join(dest ?? "", path.posix.basename(debGlob));
    if (!inStage(runtime, "RUN").some((i) => new RegExp(`apt-get install [^&]*${installed.replace(/[.*]/g, "\\$&")}`).test(argsOf(i))))
      p.push(`no RUN apt-get install ${installed} (apt resolves the package's Depends)`);
  }
  const user = dockerUser();
  if (!user) p.push("no USER");
  else if (/^(root|0)(:|$)/.test(user)) p.push(`USER ${user} is root`);
  else if (!/^[1-9]\d*(:\d+)?$/.test(user)) p.push(`USER ${user}: numeric, so that runAsNonRoot can check it`);
  const env = dockerEnv(runtime);
  p.push(...envNameProblems(env.keys(), "ENV"));
  if (env.get("FLEXI_HOST") !== "0.0.0.0") p.push(`ENV FLEXI_HOST=${env.get("FLEXI_HOST")}: a container listens on 0.0.0.0`);
  const volumes = inStage(runtime, "VOLUME").flatMap((i) => jsonArgs(i) ?? argsOf(i).split(/\s+/));
  if (!env.get("FLEXI_DATA") || !volumes.includes(env.get("FLEXI_DATA")))
    p.push(`VOLUME ${JSON.stringify(volumes)} does not hold FLEXI_DATA=${env.get("FLEXI_DATA")}`);
  const exposed = inStage(runtime, "EXPOSE").flatMap((i) => argsOf(i).split(/\s+/).map((x) => x.split("/")[0]));
  if (!exposed.includes(env.get("FLEXI_PORT"))) p.push(`EXPOSE ${exposed} is not FLEXI_PORT=${env.get("FLEXI_PORT")}`);
  const hc = inStage(runtime, "HEALTHCHECK").at(-1);
  const hcArgs = hc ? argsOf(hc) : "";
  if (!/^CMD\b/.test(hcArgs) || !hcArgs.includes("/healthz")) p.push(`HEALTHCHECK ${hcArgs || "missing"}: CMD checking /healthz`);
  const hcCmd = JSON.parse(hcArgs.replace(/^CMD\s+/, "").startsWith("[") ? hcArgs.replace(/^CMD\s+/, "") : "[]")[0];
  const hcCopy = inStage(runtime, "COPY").find((i) => argsOf(i).split(/\s+/).at(-1) === hcCmd);
  if (!hcCopy) p.push(`HEALTHCHECK runs ${hcCmd}, which no COPY puts there`);
  else {
    const from = argsOf(hcCopy).split(/\s+/)[0];
    if (!exists(from)) p.push(`COPY ${from}: no such file`);
    else if (!/^#!\/bin\/bash\b/.test(read(from))) p.push(`${from} is not a bash script (slim images have bash, no curl)`);
  }
  const stop = inStage(runtime, "STOPSIGNAL").at(-1);
  if (stop && argsOf(stop) !== "SIGTERM") p.push(`STOPSIGNAL ${argsOf(stop)}: the server drains on SIGTERM`);
  if (!stop) p.push("no STOPSIGNAL SIGTERM");
  const ep = jsonArgs(inStage(runtime, "ENTRYPOINT").at(-1) ?? { getArgumentsContent: () => "" });
  if (JSON.stringify(ep) !== JSON.stringify([BINARY])) p.push(`ENTRYPOINT ${JSON.stringify(ep)}, expected ["${BINARY}"] (the .deb's)`);
  const cmd = jsonArgs(inStage(runtime, "CMD").at(-1) ?? { getArgumentsContent: () => "" });
  if (JSON.stringify(cmd) !== JSON.stringify(["serve"])) p.push(`CMD ${JSON.stringify(cmd)}: ["serve"], configured by ENV`);
});

await check("deploy/Dockerfile.dockerignore keeps host build trees and npm packages out of the context", (p) => {
  if (!exists("deploy/Dockerfile.dockerignore")) return p.push("missing");
  const lines = read("deploy/Dockerfile.dockerignore").split("\n").map((l) => l.trim());
  for (const want of ["build*/", "**/node_modules/", "tools/.node/", "web_client/dist/"])
    if (!lines.includes(want)) p.push(`does not exclude ${want}`);
});

// ---- systemd -----------------------------------------------------------------------------------

const UNIT = "deploy/systemd/flexistickers.service";
const ENVFILE = "deploy/systemd/flexistickers.env";
/** [section] key=value lines; repeated keys collect. */
function parseUnit(text) {
  const out = {};
  let section = "";
  for (const raw of text.split("\n")) {
    const line = raw.trim();
    if (!line || line.startsWith("#") || line.startsWith(";")) continue;
    const sec = /^\[(.+)\]$/.exec(line);
    if (sec) {
      section = sec[1];
      out[section] ??= {};
      continue;
    }
    const eq = line.indexOf("=");
    if (eq > 0) (out[section][line.slice(0, eq).trim()] ??= []).push(line.slice(eq + 1).trim());
  }
  return out;
}
const unit = exists(UNIT) ? parseUnit(read(UNIT)) : {};
const svc = unit.Service ?? {};
const last = (k) => svc[k]?.at(-1);
const unitEnv = new Map();
for (const e of svc.Environment ?? [])
  for (const m of e.matchAll(/"([^"=]+)=([^"]*)"|([^\s"=]+)=(\S*)/g)) unitEnv.set(m[1] ?? m[3], m[2] ?? m[4]);

await check(`${UNIT}: runs the .deb's executable, hardened, state in StateDirectory`, (p) => {
  if (!svc.ExecStart) return p.push("no [Service] ExecStart");
  if (last("ExecStart") !== `${BINARY} serve`) p.push(`ExecStart=${last("ExecStart")}, expected ${BINARY} serve`);
  const dyn = last("DynamicUser") === "yes";
  const user = last("User");
  if (!dyn && (!user || user === "root" || user === "0")) p.push("neither DynamicUser=yes nor a non-root User=");
  if (!["strict", "full", "yes"].includes(last("ProtectSystem"))) p.push(`ProtectSystem=${last("ProtectSystem")}`);
  if (last("NoNewPrivileges") !== "yes" && !dyn) p.push("NoNewPrivileges is not yes");
  const state = last("StateDirectory");
  if (!state) p.push("no StateDirectory");
  const data = unitEnv.get("FLEXI_DATA");
  if (![`%S/${state}`, `/var/lib/${state}`].includes(data)) p.push(`FLEXI_DATA=${data} is not the StateDirectory (%S/${state})`);
  if (last("PrivateTmp") !== "yes" && !dyn) p.push("no private /tmp (the server writes temporary files there)");
  if (last("MemoryDenyWriteExecute") === "yes")
    p.push("MemoryDenyWriteExecute=yes breaks the EGL renderer (llvmpipe JIT-compiles shaders)");
  const ks = last("KillSignal");
  if (ks && ks !== "SIGTERM") p.push(`KillSignal=${ks}: the server drains on SIGTERM`);
  const stopS = Number(/^(\d+)s?$/.exec(last("TimeoutStopSec") ?? "")?.[1] ?? 90);
  if (!(stopS >= DRAIN_S + STOP_MARGIN_S)) p.push(`TimeoutStopSec=${last("TimeoutStopSec")} < drain ${DRAIN_S} s + ${STOP_MARGIN_S}`);
  if (!(unit.Install?.WantedBy ?? []).length) p.push("no [Install] WantedBy (systemctl enable)");
});

await check(`${UNIT} and ${ENVFILE}: every variable known, the file lists every flag`, (p) => {
  p.push(...envNameProblems(unitEnv.keys(), "Environment="));
  const files = svc.EnvironmentFile ?? [];
  if (!files.includes("-/etc/flexistickers/flexistickers.env"))
    p.push(`EnvironmentFile=${files}: expected -/etc/flexistickers/flexistickers.env (optional)`);
  if (!exists(ENVFILE)) return p.push(`${ENVFILE} missing`);
  const set = new Set(), listed = new Set();
  for (const raw of read(ENVFILE).split("\n")) {
    const m = /^(#\s*)?([A-Za-z_][A-Za-z0-9_]*)=/.exec(raw.trim());
    if (!m) continue;
    if (!m[1]) set.add(m[2]); // set; a commented line only documents the variable
    listed.add(m[2]);
  }
  p.push(...envNameProblems(listed, ENVFILE));
  const missing = missingFlags(listed);
  if (missing.length) p.push(`${ENVFILE} does not list ${missing.join(", ")}`);
  if (set.has("FLEXI_DATA")) p.push(`${ENVFILE} sets FLEXI_DATA: the unit's StateDirectory is the only writable place`);
});

// ---- Kubernetes, scale-out (deploy/kubernetes-scaleout) ------------------------------------------
// Several nodes on one PostgreSQL store behind HAProxy: the same schema and strict-field checks as
// deploy/kubernetes, then this topology's invariants (deploy/README.md "Scale-out").

const SCALE_DIR = "deploy/kubernetes-scaleout";
const scaleFiles = exists(SCALE_DIR) ? fs.readdirSync(path.join(src, SCALE_DIR)).filter((f) => /\.ya?ml$/.test(f)).sort() : [];
const scaleObjects = [];
let scaleKustomization = null;

await check(`${SCALE_DIR}: every file parses as YAML, the kustomization lists exactly the manifests`, (p) => {
  if (scaleFiles.length === 0) return p.push("no YAML files");
  for (const f of scaleFiles) {
    const docs = YAML.parseAllDocuments(read(`${SCALE_DIR}/${f}`), { uniqueKeys: true, strict: true });
    docs.forEach((d, i) => {
      for (const e of [...d.errors, ...d.warnings]) p.push(`${f} document ${i + 1}: ${e.message}`);
      const obj = d.toJS();
      if (obj == null) return;
      if (obj.kind === "Kustomization") scaleKustomization = { file: f, obj };
      else scaleObjects.push({ file: f, index: i, obj });
    });
  }
  if (!scaleKustomization) return p.push("no kustomization.yaml");
  const listed = [...(scaleKustomization.obj.resources ?? [])].sort();
  const manifests = scaleFiles.filter((f) => f !== scaleKustomization.file);
  if (JSON.stringify(listed) !== JSON.stringify(manifests))
    p.push(`resources ${JSON.stringify(listed)} but the folder has ${JSON.stringify(manifests)}`);
});

await check(`${SCALE_DIR}: every object validates against the Kubernetes API schemas, no unknown field`, async (p) => {
  await checkApiObjects(scaleObjects, p);
});

const scaleKind = (kind) => scaleObjects.filter(({ obj }) => obj.kind === kind).map(({ obj }) => obj);
const nodesSts = scaleKind("StatefulSet")[0];
const nodesPod = nodesSts?.spec?.template?.spec ?? {};
const nodesLabels = nodesSts?.spec?.template?.metadata?.labels ?? {};
const nodesContainer = nodesPod.containers?.[0] ?? {};
const nodesEnv = new Map();  // name -> {value} or the env entry
for (const ef of nodesContainer.envFrom ?? []) {
  const cm = scaleKind("ConfigMap").find((c) => c.metadata?.name === ef.configMapRef?.name);
  for (const [k, v] of Object.entries(cm?.data ?? {})) nodesEnv.set(k, { value: v, from: "configmap" });
}
for (const e of nodesContainer.env ?? []) nodesEnv.set(e.name, e);
const balancer = scaleKind("Deployment").find((d) => (d.spec?.template?.spec?.containers ?? []).some((c) => c.image?.startsWith("haproxy")));
const balancerLabels = balancer?.spec?.template?.metadata?.labels ?? {};
const haproxyCfgMap = scaleKind("ConfigMap").find((c) => typeof c.data?.["haproxy.cfg"] === "string");
const haproxyCfg = haproxyCfgMap?.data?.["haproxy.cfg"] ?? "";
// server nodeK NAME:PORT id K ... in the hashing backend.
const haproxyServers = [...haproxyCfg.matchAll(/^\s*server (node(\d+)) (\S+):(\d+) id (\d+) check\b/gm)].map((m) => ({
  name: m[1], k: Number(m[2]), host: m[3], port: Number(m[4]), id: Number(m[5]),
}));

await check("kubernetes-scaleout: the nodes are a StatefulSet of several stateless pods, each its own lease id", (p) => {
  if (!nodesSts) return p.push("no StatefulSet");
  const s = nodesSts.spec;
  if (!(s.replicas >= 2)) p.push(`replicas ${s.replicas}: scale-out means several nodes`);
  if (!subset(s.selector?.matchLabels, nodesLabels)) p.push("selector does not match the pod template's labels");
  if ((s.volumeClaimTemplates ?? []).length) p.push("volumeClaimTemplates: the sessions are in PostgreSQL, the nodes keep no state");
  const gov = scaleKind("Service").find((x) => x.metadata?.name === s.serviceName);
  if (!gov || gov.spec?.clusterIP !== "None") p.push(`serviceName ${s.serviceName} is no headless Service here (stable pod names)`);
  else if (!subset(gov.spec?.selector, nodesLabels)) p.push(`Service ${s.serviceName} selects no node pod`);
  const id = nodesEnv.get("FLEXI_NODE_ID");
  if (id?.valueFrom?.fieldRef?.fieldPath !== "metadata.name") p.push("FLEXI_NODE_ID is not the pod's name (fieldRef metadata.name)");
  const store = nodesEnv.get("FLEXI_STORE");
  if (!store?.valueFrom?.secretKeyRef) p.push("FLEXI_STORE (the PostgreSQL DSN, with its password) is not from a Secret");
  const tok = nodesEnv.get("FLEXI_TOKEN");
  if (tok && !tok.valueFrom?.secretKeyRef) p.push("FLEXI_TOKEN is not from a Secret");
  p.push(...envNameProblems([...nodesEnv.keys()], "node environment"));
  const missing = missingFlags(new Set(nodesEnv.keys()));
  if (missing.length) p.push(`flags not set in the ConfigMap or env: ${missing.join(", ")}`);
  if (!(Number(nodesEnv.get("FLEXI_LEASE_SECONDS")?.value) > 0)) p.push("FLEXI_LEASE_SECONDS is not set");
});

await check("kubernetes-scaleout: readiness fails while a node drains, and its leases go before SIGKILL", (p) => {
  const ready = nodesContainer.readinessProbe;
  if (ready?.httpGet?.path !== "/readyz") p.push("no readiness probe on /readyz");
  const pre = preStopSeconds(nodesContainer.lifecycle?.preStop);
  if (!(pre > 0)) p.push("no preStop sleep");
  const delay = Number(nodesEnv.get("FLEXI_SHUTDOWN_DELAY")?.value);
  if (!(delay > 0)) p.push("FLEXI_SHUTDOWN_DELAY is 0: /readyz must answer 503 while the node is still serving");
  const grace = nodesPod.terminationGracePeriodSeconds ?? 30;
  const need = (pre > 0 ? pre : 0) + (delay > 0 ? delay : 0) + DRAIN_S + STOP_MARGIN_S;
  if (!(grace >= need))
    p.push(`terminationGracePeriodSeconds ${grace} < preStop ${pre} + shutdown delay ${delay} + drain ${DRAIN_S} + ${STOP_MARGIN_S}: the leases would not be released`);
});

await check("kubernetes-scaleout: a PodDisruptionBudget lets one node go at a time", (p) => {
  const pdb = scaleKind("PodDisruptionBudget").find((x) => subset(x.spec?.selector?.matchLabels, nodesLabels));
  if (!pdb) return p.push("no PodDisruptionBudget selects the nodes");
  const s = pdb.spec;
  const ok = s.maxUnavailable === 1 || (Number.isInteger(s.minAvailable) && s.minAvailable >= (nodesSts?.spec?.replicas ?? 0) - 1);
  if (!ok) p.push(`maxUnavailable ${s.maxUnavailable} / minAvailable ${s.minAvailable}: more than one node at a time`);
});

await check("kubernetes-scaleout: the HPA scales the nodes on CPU, down slowly, within HAProxy's servers", (p) => {
  const hpa = scaleKind("HorizontalPodAutoscaler")[0];
  if (!hpa) return p.push("no HorizontalPodAutoscaler");
  const s = hpa.spec;
  if (s.scaleTargetRef?.kind !== "StatefulSet" || s.scaleTargetRef?.name !== nodesSts?.metadata?.name)
    p.push(`scaleTargetRef ${JSON.stringify(s.scaleTargetRef)} is not the nodes' StatefulSet`);
  if (!(s.metrics ?? []).some((m) => m.type === "Resource" && m.resource?.name === "cpu")) p.push("no CPU metric");
  if (!nodesContainer.resources?.requests?.cpu) p.push("the nodes request no CPU: utilization has no base");
  if (!(s.minReplicas >= 2)) p.push(`minReplicas ${s.minReplicas}`);
  if (!(s.behavior?.scaleDown?.stabilizationWindowSeconds >= 300))
    p.push(`scaleDown stabilizationWindowSeconds ${s.behavior?.scaleDown?.stabilizationWindowSeconds}: scaling down moves sessions, keep it slow (>= 300)`);
  if (!(s.maxReplicas <= haproxyServers.length))
    p.push(`maxReplicas ${s.maxReplicas} but HAProxy lists ${haproxyServers.length} servers: the extra pods would get no session`);
});

await check("kubernetes-scaleout: HAProxy hashes the session id onto the StatefulSet's stable names", (p) => {
  if (!balancer) return p.push("no HAProxy Deployment");
  if (!haproxyCfg) return p.push("no ConfigMap with haproxy.cfg");
  const mounted = (balancer.spec.template.spec.volumes ?? []).some((v) => v.configMap?.name === haproxyCfgMap.metadata.name);
  if (!mounted) p.push(`the HAProxy Deployment does not mount ConfigMap ${haproxyCfgMap.metadata.name}`);
  if (!(balancer.spec.replicas >= 2)) p.push(`HAProxy replicas ${balancer.spec.replicas}: the entry should not be one pod`);
  for (const must of ["balance hash path,field(4,/)", "hash-type consistent", "timeout tunnel", "on-marked-down shutdown-sessions",
                      "http-check send meth GET uri /readyz"])
    if (!haproxyCfg.includes(must)) p.push(`haproxy.cfg lacks "${must}"`);
  if (haproxyServers.length === 0) p.push("haproxy.cfg has no `server nodeK HOST:PORT id K check` lines");
  const port = Number(nodesEnv.get("FLEXI_PORT")?.value);
  haproxyServers.forEach((sv, i) => {
    const want = `${nodesSts?.metadata?.name}-${i}.${nodesSts?.spec?.serviceName}`;
    if (sv.k !== i + 1 || sv.id !== i + 1) p.push(`${sv.name}: expected node${i + 1} with id ${i + 1} (fixed ids: the same ring everywhere)`);
    if (sv.host !== want) p.push(`${sv.name}: ${sv.host}, expected the pod's stable name ${want}`);
    if (sv.port !== port) p.push(`${sv.name}: port ${sv.port} but FLEXI_PORT=${port}`);
  });
  const client = scaleKind("Service").find((x) => subset(x.spec?.selector, balancerLabels));
  if (!client) p.push("no Service selects the HAProxy pods (the entry)");
  const haproxy = ["/usr/sbin/haproxy", "/usr/bin/haproxy"].find((b) => fs.existsSync(b));
  if (haproxy) {
    const tmp = fs.mkdtempSync(path.join(os.tmpdir(), "flexi_haproxy_"));
    fs.writeFileSync(path.join(tmp, "haproxy.cfg"), haproxyCfg);
    const r = spawnSync(haproxy, ["-dW", "-c", "-f", path.join(tmp, "haproxy.cfg")], { encoding: "utf8" });
    fs.rmSync(tmp, { recursive: true, force: true });
    if (r.status !== 0) p.push(`haproxy -c: ${(r.stdout + r.stderr).trim()}`);
  }
});

// ---- Compose (deploy/compose/compose.yaml) -------------------------------------------------------

const COMPOSE = "deploy/compose/compose.yaml";
await check(`${COMPOSE}: PostgreSQL on a volume, three nodes with their own ids on it, HAProxy in front`, (p) => {
  if (!exists(COMPOSE)) return p.push("missing");
  const doc = YAML.parseDocument(read(COMPOSE), { uniqueKeys: true, merge: true });
  for (const e of [...doc.errors, ...doc.warnings]) p.push(e.message);
  const c = doc.toJS({ maxAliasCount: 100 });
  const sv = c?.services ?? {};
  const pgName = Object.keys(sv).find((n) => /^postgres(ql)?:15/.test(sv[n].image ?? ""));
  if (!pgName) return p.push("no postgres:15 service");
  const pgVol = (sv[pgName].volumes ?? []).find((v) => String(v).endsWith(":/var/lib/postgresql/data"));
  if (!pgVol || !(String(pgVol).split(":")[0] in (c.volumes ?? {}))) p.push("PostgreSQL's data is not on a named volume");
  if (!sv[pgName].healthcheck) p.push("PostgreSQL has no health check for the nodes to wait on");
  const nodes = Object.entries(sv).filter(([, s]) => (s.image ?? "").startsWith("flexistickers"));
  if (nodes.length !== 3) p.push(`${nodes.length} flexistickers services, expected 3`);
  const ids = new Set();
  for (const [n, s] of nodes) {
    const env = s.environment ?? {};
    p.push(...envNameProblems(Object.keys(env), `${COMPOSE} ${n}`));
    if (!env.FLEXI_NODE_ID) p.push(`${n}: no FLEXI_NODE_ID`);
    ids.add(env.FLEXI_NODE_ID);
    const store = String(env.FLEXI_STORE ?? "");
    if (!store.startsWith("postgresql://") || !store.includes(`@${pgName}:5432/`)) p.push(`${n}: FLEXI_STORE ${store} is not the ${pgName} service`);
    if (s.depends_on?.[pgName]?.condition !== "service_healthy") p.push(`${n}: does not wait for ${pgName} to be healthy`);
  }
  if (ids.size !== nodes.length) p.push(`node ids ${[...ids].join(", ")}: each node needs its own`);
  const lb = Object.entries(sv).find(([, s]) => (s.image ?? "").startsWith("haproxy:"));
  if (!lb) return p.push("no haproxy service");
  const [lbName, lbs] = lb;
  if (!(lbs.volumes ?? []).some((v) => String(v).startsWith("../haproxy/haproxy.cfg:")))
    p.push(`${lbName} does not mount deploy/haproxy/haproxy.cfg`);
  const addrs = [1, 2, 3].map((k) => lbs.environment?.[`NODE${k}_ADDR`]);
  const names = nodes.map(([n]) => `${n}:8080`).sort();
  if (JSON.stringify([...addrs].sort()) !== JSON.stringify(names)) p.push(`NODE1..3_ADDR ${addrs.join(", ")} are not the nodes (${names.join(", ")})`);
  const cfg = exists("deploy/haproxy/haproxy.cfg") ? read("deploy/haproxy/haproxy.cfg") : "";
  for (const k of [1, 2, 3]) if (!cfg.includes(`"\${NODE${k}_ADDR}" id ${k} check`)) p.push(`deploy/haproxy/haproxy.cfg does not take node${k} from NODE${k}_ADDR`);
});

// ---- Everything in deploy/ -----------------------------------------------------------------------

function walk(rel) {
  return fs.readdirSync(path.join(src, rel), { withFileTypes: true }).flatMap((d) =>
    d.isDirectory() ? walk(`${rel}/${d.name}`) : [`${rel}/${d.name}`],
  );
}
const deployFiles = exists("deploy") ? walk("deploy") : [];

await check("deploy/: every FLEXI_* name in any file is a flag's variable", (p) => {
  for (const f of deployFiles)
    for (const m of read(f).matchAll(/\bFLEXI_[A-Z0-9_]+\b/g))
      if (!FLAG_ENVS.has(m[0])) p.push(`${f}: ${m[0]} is no flag's variable (cli/main.cpp envname)`);
});

await check("deploy/README.md names every file of deploy/", (p) => {
  if (!exists("deploy/README.md")) return p.push("missing");
  const doc = read("deploy/README.md");
  for (const f of deployFiles) {
    const rel = f.slice("deploy/".length);
    if (rel !== "README.md" && !doc.includes(rel)) p.push(`does not explain ${rel}`);
  }
});

console.log(`${passed} passed, ${failures.length} failed`);
process.exit(failures.length ? 1 : 0);
