# Generates protocol/openapi.json from protocol/schemas: python3 protocol/tools/make_openapi.py protocol
# (the REST paths are written here; the shared schemas are copied from the JSON Schemas with their
# $refs rewritten into #/components/schemas). tests/protocol/validate_examples.mjs checks that the
# result agrees with the schemas and the golden examples.
import json, copy, re, sys
root = sys.argv[1]
S = lambda f: json.load(open(f"{root}/schemas/{f}"))
edit, cons, mapping, srv = S("edit.schema.json"), S("constraints.schema.json"), S("mapping.schema.json"), S("ws_server_message.schema.json")

def rewrite(node, table):
    if isinstance(node, list): return [rewrite(x, table) for x in node]
    if not isinstance(node, dict): return node
    out = {}
    for k, v in node.items():
        if k == "$ref": out[k] = table(v)
        else: out[k] = rewrite(v, table)
    return out

C = {}
def cname(s): return "".join(p[:1].upper() + p[1:] for p in re.split(r"[_]", s))
cons_map = {"meshPoint": "MeshPoint", "imagePoint": "ImagePoint", "constraint": "Constraint"}
def cons_table(ref):
    m = re.match(r"^(?:constraints\.schema\.json)?#/\$defs/(\w+)$", ref)
    return "#/components/schemas/" + cons_map[m.group(1)]
for d, n in cons_map.items():
    C[n] = rewrite(cons["$defs"][d], cons_table)
C["ConstraintSet"] = rewrite({k: v for k, v in cons.items() if k not in ("$schema", "$id", "$defs")}, cons_table)

ops = ["add_sticker", "update_sticker", "remove_sticker", "move_sticker", "add_constraint", "move_constraint", "delete_constraint", "undo", "redo"]
field_defs = [k for k in edit["$defs"] if k not in ops]
field_map = {k: "Edit" + cname(k) for k in field_defs}
field_map.update({k: "Edit" + cname(k) for k in ops})
def edit_table(ref):
    m = re.match(r"^constraints\.schema\.json#/\$defs/(\w+)$", ref)
    if m: return "#/components/schemas/" + cons_map[m.group(1)]
    m = re.match(r"^#/\$defs/(\w+)$", ref)
    return "#/components/schemas/" + field_map[m.group(1)]
for k in field_defs:
    C[field_map[k]] = rewrite(edit["$defs"][k], edit_table)
for k in ops:
    d = rewrite(edit["$defs"][k], edit_table)
    d["additionalProperties"] = False  # closed here (no seq on REST)
    C[field_map[k]] = d
C["Edit"] = {"description": edit["description"].split(" The ops are closed")[0],
             "oneOf": [{"$ref": "#/components/schemas/" + field_map[k]} for k in ops],
             "discriminator": {"propertyName": "op", "mapping": {k: "#/components/schemas/" + field_map[k] for k in ops}}}

def body_of(op, drop, desc):
    d = copy.deepcopy(C[field_map[op]])
    d["properties"] = {k: v for k, v in d["properties"].items() if k not in drop}
    d["required"] = [r for r in d.get("required", []) if r not in drop]
    if not d["required"]: del d["required"]
    d["description"] = desc
    d.pop("anyOf", None)
    return d
C["StickerCreate"] = body_of("add_sticker", ["op"], "add_sticker's fields (the server sets op).")
C["StickerUpdate"] = body_of("update_sticker", ["op", "sticker"], "update_sticker's fields (the sticker is in the path); an empty body changes nothing but still makes a revision.")
C["ConstraintCreate"] = body_of("add_constraint", ["op", "sticker"], "add_constraint's fields (the sticker is in the path).")
C["ConstraintUpdate"] = body_of("move_constraint", ["op", "sticker", "constraint"], "move_constraint's fields: mesh, image or both, and the optional drag gesture id (the sticker and constraint are in the path).")
C["ConstraintUpdate"]["minProperties"] = 1

map_table = lambda ref: ref
C["Mapping"] = {k: v for k, v in mapping.items() if k not in ("$schema", "$id")}

srv_map = {"revision": "Revision", "sessionId": "SessionId", "sticker": "Sticker", "sessionState": "SessionState", "sessionDescription": "SessionDescription"}
def srv_table(ref):
    m = re.match(r"^constraints\.schema\.json#/\$defs/(\w+)$", ref)
    if m: return "#/components/schemas/" + cons_map[m.group(1)]
    m = re.match(r"^#/\$defs/(\w+)$", ref)
    return "#/components/schemas/" + srv_map[m.group(1)]
for k, n in srv_map.items():
    C[n] = rewrite(srv["$defs"][k], srv_table)
C["SessionDescription"]["additionalProperties"] = False
C["EditResult"] = {"type": "object", "required": ["revision"], "additionalProperties": False, "properties": {
    "revision": {"$ref": "#/components/schemas/Revision"},
    "created": {"description": "Id of the sticker or constraint the edit created.", "type": "string"}}}
C["ImageUploaded"] = {"type": "object", "required": ["image", "width", "height"], "additionalProperties": False, "properties": {
    "image": {"description": "Asset id (64 hex digits, SHA-256 of the bytes): the \"image\" or \"mask\" of a sticker.", "type": "string", "pattern": "^[0-9a-f]{64}$"},
    "width": {"type": "integer", "minimum": 1}, "height": {"type": "integer", "minimum": 1}}}
C["Problem"] = {"description": "RFC 9457 problem details.", "type": "object", "required": ["type", "title", "status", "detail"], "properties": {
    "type": {"type": "string", "const": "about:blank"}, "title": {"type": "string"}, "status": {"type": "integer", "minimum": 400, "maximum": 599},
    "detail": {"description": "What went wrong, naming the field (e.g. \"mesh.vertex: vertex 5000 does not exist (the mesh has 100)\").", "type": "string"}}}

R = lambda name: {"$ref": "#/components/responses/" + name}
P = lambda name: {"$ref": "#/components/parameters/" + name}
problem = lambda desc: {"description": desc, "content": {"application/problem+json": {"schema": {"$ref": "#/components/schemas/Problem"}}}}
responses = {
  "BadRequest": problem("Malformed request: body not JSON or not an object, JSON nested deeper than 64 levels or with a duplicate key (the detail names it), bad query parameter, bad mesh or image file (parse error)."),
  "Forbidden": problem("The demo session cannot be deleted."),
  "TooManyRequests": dict(problem("Too many connections or WebSockets from this client address (the transport's per-address limits)."), headers={"Retry-After": {"schema": {"type": "integer"}}}),
  "Unauthorized": dict(problem("The server has a bearer token and the request did not carry it."), headers={"WWW-Authenticate": {"schema": {"type": "string", "const": "Bearer"}}}),
  "NotFound": problem("No such session (or resource)."),
  "MethodNotAllowed": problem("Method not allowed on this path."),
  "Conflict": problem("A failed precondition: nothing to undo / redo, a sticker with no mapping yet."),
  "TooLarge": problem("A limit: upload size, mesh faces, image pixels, stickers per session, constraints per sticker."),
  "Unprocessable": problem("The edit was rejected: unknown op or field, wrong type, unknown sticker or constraint id, a point outside the mesh, an index out of range."),
  "Internal": problem("Store or I/O failure."),
  "Unavailable": problem("The server holds its maximum number of sessions (Retry-After says when to try again)."),
  "EditResult": {"description": "The edit is durable and applied.", "content": {"application/json": {"schema": {"$ref": "#/components/schemas/EditResult"}}}},
  "Created": {"description": "The edit is durable and applied; \"created\" is the new id.", "content": {"application/json": {"schema": {"$ref": "#/components/schemas/EditResult"}}}},
}
def errs(*codes):
    names = {"400": "BadRequest", "401": "Unauthorized", "403": "Forbidden", "404": "NotFound", "429": "TooManyRequests", "405": "MethodNotAllowed", "409": "Conflict", "413": "TooLarge", "422": "Unprocessable", "500": "Internal", "503": "Unavailable"}
    return {c: R(names[c]) for c in codes}
params = {
  "SessionId": {"name": "id", "in": "path", "required": True, "description": "Session id (32 lowercase hex digits).", "schema": {"$ref": "#/components/schemas/SessionId"}},
  "StickerId": {"name": "sticker", "in": "path", "required": True, "description": "Sticker id (\"sN\").", "schema": {"type": "string"}},
  "ConstraintId": {"name": "constraint", "in": "path", "required": True, "description": "Constraint id (\"cN\").", "schema": {"type": "string"}},
  "AssetId": {"name": "asset", "in": "path", "required": True, "description": "Asset id (64 hex digits, SHA-256 of the bytes): a sticker's \"image\" or \"mask\".", "schema": {"type": "string", "pattern": "^[0-9a-f]{64}$"}},
}
edit_errs = lambda: errs("400", "401", "404", "413", "422", "500")
def json_body(ref, required=True, desc=None):
    b = {"required": required, "content": {"application/json": {"schema": {"$ref": "#/components/schemas/" + ref}}}}
    if desc: b["description"] = desc
    return b
paths = {
 "/v1/sessions": {"post": {"operationId": "createSession", "summary": "Create a session from a mesh file",
   "description": "The body is the mesh file itself (OBJ, PLY, OFF, glTF with data-URI buffers, GLB, Draco); the format comes from the bytes, else from ?format or the X-Filename header. Builds the atlas (the mesh's UVs, else generated); the session starts at revision 0.",
   "parameters": [{"name": "format", "in": "query", "required": False, "description": "Format hint when the bytes do not tell: an extension or file name.", "schema": {"type": "string", "examples": ["obj", "ply", "off", "gltf", "glb", "drc"]}},
                  {"name": "X-Filename", "in": "header", "required": False, "description": "The upload's file name, used as the format hint when ?format is absent.", "schema": {"type": "string"}},
                  {"name": "async", "in": "query", "required": False, "description": "1: answer 202 once the mesh is read; the setup (atlas, factorization) goes on, its progress at GET /v1/sessions/{id} (202 while building) and as progress messages on the session's WebSocket.", "schema": {"type": "string", "enum": ["0", "1"]}}],
   "requestBody": {"required": True, "content": {"application/octet-stream": {"schema": {"type": "string", "format": "binary"}}}},
   "responses": dict({"201": {"description": "Created.", "content": {"application/json": {"schema": {"$ref": "#/components/schemas/SessionDescription"}}}},
                      "202": {"description": "Accepted (?async=1): the session is being built.", "headers": {"Location": {"schema": {"type": "string"}}},
                              "content": {"application/json": {"schema": {"$ref": "#/components/schemas/BuildProgress"}}}}}, **errs("400", "401", "405", "413", "422", "429", "500", "503"))}},
 "/v1/sessions/{id}": {"parameters": [P("SessionId")], "get": {"operationId": "getSession", "summary": "Session description and state",
   "responses": dict({"202": {"description": "The session is still being built (POST ?async=1).", "content": {"application/json": {"schema": {"$ref": "#/components/schemas/BuildProgress"}}}}, "200": {"description": "The session (what the WebSocket hello carries, without op and session).", "content": {"application/json": {"schema": {"$ref": "#/components/schemas/SessionDescription"}}}}}, **errs("401", "404", "405", "500"))},
   "delete": {"operationId": "deleteSession", "summary": "Delete a session",
     "description": "Removes the session's journal and snapshots, and the assets (mesh, photos, masks) no other session uses. Its WebSocket clients get an error message and a close with code 4404. Servers started with --session-ttl delete idle sessions the same way. The demo session cannot be deleted.",
     "responses": dict({"204": {"description": "Deleted."}, "409": problem("The session is still being built (POST ?async=1).")}, **errs("401", "403", "404", "500"))}},
 "/v1/sessions/{id}/images": {"parameters": [P("SessionId")], "post": {"operationId": "uploadImage", "summary": "Upload a photo or mask",
   "description": "The body is the image file (PNG, JPEG, ...). Stored once by content hash; the returned id is what add_sticker's image and mask name.",
   "requestBody": {"required": True, "content": {"application/octet-stream": {"schema": {"type": "string", "format": "binary"}}}},
   "responses": dict({"201": {"description": "Stored.", "content": {"application/json": {"schema": {"$ref": "#/components/schemas/ImageUploaded"}}}}}, **errs("400", "401", "404", "405", "413", "422", "500"))}},
 "/v1/sessions/{id}/edits": {"parameters": [P("SessionId")], "post": {"operationId": "postEdit", "summary": "Apply one edit (any op, undo and redo included)",
   "requestBody": json_body("Edit"), "responses": dict({"200": R("EditResult")}, **edit_errs(), **errs("405", "409"))}},
 "/v1/sessions/{id}/stickers": {"parameters": [P("SessionId")], "post": {"operationId": "addSticker", "summary": "Add a sticker (add_sticker)",
   "requestBody": json_body("StickerCreate"), "responses": dict({"201": R("Created")}, **edit_errs(), **errs("405"))}},
 "/v1/sessions/{id}/stickers/{sticker}": {"parameters": [P("SessionId"), P("StickerId")],
   "patch": {"operationId": "updateSticker", "summary": "Change a sticker's options (update_sticker)", "requestBody": json_body("StickerUpdate", False), "responses": dict({"200": R("EditResult")}, **edit_errs())},
   "delete": {"operationId": "removeSticker", "summary": "Remove a sticker (remove_sticker)", "responses": dict({"200": R("EditResult")}, **edit_errs(), **errs("405"))}},
 "/v1/sessions/{id}/stickers/{sticker}/constraints": {"parameters": [P("SessionId"), P("StickerId")],
   "post": {"operationId": "addConstraint", "summary": "Add a constraint (add_constraint)", "requestBody": json_body("ConstraintCreate"), "responses": dict({"201": R("Created")}, **edit_errs(), **errs("405"))}},
 "/v1/sessions/{id}/stickers/{sticker}/constraints/{constraint}": {"parameters": [P("SessionId"), P("StickerId"), P("ConstraintId")],
   "patch": {"operationId": "moveConstraint", "summary": "Move a constraint on the mesh and/or in the image (move_constraint)", "requestBody": json_body("ConstraintUpdate"), "responses": dict({"200": R("EditResult")}, **edit_errs())},
   "delete": {"operationId": "deleteConstraint", "summary": "Delete a constraint (delete_constraint)", "responses": dict({"200": R("EditResult")}, **edit_errs(), **errs("405"))}},
 "/v1/sessions/{id}/undo": {"parameters": [P("SessionId")], "post": {"operationId": "undo", "summary": "Undo the last change (a new revision)", "responses": dict({"200": R("EditResult")}, **errs("401", "404", "405", "409", "500"))}},
 "/v1/sessions/{id}/redo": {"parameters": [P("SessionId")], "post": {"operationId": "redo", "summary": "Redo what the last undo took back (a new revision)", "responses": dict({"200": R("EditResult")}, **errs("401", "404", "405", "409", "500"))}},
}
atlas_params = [{"name": "format", "in": "query", "required": False, "schema": {"type": "string", "enum": ["png", "jpeg"], "default": "png"}},
                {"name": "size", "in": "query", "required": False, "description": "Width in texels, 1 .. the atlas width (height scales alike); default the full atlas.", "schema": {"type": "integer", "minimum": 1}}]
atlas_ok = {"description": "The atlas painted at the current revision (RGBA; alpha = sticker coverage).",
            "headers": {"X-Revision": {"description": "The revision the atlas shows.", "schema": {"type": "integer", "minimum": 0}}},
            "content": {"image/png": {"schema": {"type": "string", "format": "binary"}}, "image/jpeg": {"schema": {"type": "string", "format": "binary"}}}}
paths["/v1/sessions/{id}/atlas"] = {"parameters": [P("SessionId")],
  "get": {"operationId": "getAtlas", "summary": "The texture atlas", "parameters": atlas_params, "responses": dict({"200": atlas_ok}, **errs("400", "401", "404", "405", "500"))},
  "head": {"operationId": "headAtlas", "summary": "The atlas's headers", "parameters": atlas_params, "responses": dict({"200": {"description": "As GET, no body.", "headers": atlas_ok["headers"]}}, **errs("400", "401", "404", "500"))}}
paths["/v1/sessions/{id}/model.glb"] = {"parameters": [P("SessionId")], "get": {"operationId": "getModel", "summary": "The textured model (glTF binary, atlas embedded as PNG)",
  "parameters": [{"name": "draco", "in": "query", "required": False, "description": "1: Draco-compress the geometry (KHR_draco_mesh_compression).", "schema": {"type": "string", "enum": ["0", "1"]}}],
  "responses": dict({"200": {"description": "GLB.", "content": {"model/gltf-binary": {"schema": {"type": "string", "format": "binary"}}}}}, **errs("401", "404", "405", "500"))}}
C["BuildProgress"] = {"type": "object", "required": ["id", "status"], "additionalProperties": False,
  "properties": {"id": {"$ref": "#/components/schemas/SessionId"}, "status": {"const": "building"},
                 "stage": {"enum": ["reading", "atlas", "geodesics", "painter", "ready"]}, "fraction": {"type": "number", "minimum": 0, "maximum": 1}}}
paths["/v1/sessions/{id}/model.zip"] = {"parameters": [P("SessionId")], "get": {"operationId": "getModelObjZip", "summary": "The textured model as OBJ: a ZIP of model.obj, model.mtl and model.png",
  "responses": dict({"200": {"description": "ZIP (deflate).", "content": {"application/zip": {"schema": {"type": "string", "format": "binary"}}}}}, **errs("401", "404", "405", "500"))}}
paths["/v1/sessions/{id}/mapping"] = {"parameters": [P("SessionId")], "get": {"operationId": "getMapping", "summary": "A sticker's per-vertex mapping T(v), for overlays",
  "parameters": [{"name": "sticker", "in": "query", "required": True, "schema": {"type": "string"}}],
  "responses": dict({"200": {"description": "mapping.schema.json plus the revision and sticker it is for.", "content": {"application/json": {"schema": {"$ref": "#/components/schemas/MappingAtRevision"}}}}}, **errs("401", "404", "405", "409", "500"))}}
image_media = ["image/png", "image/jpeg", "image/gif", "image/webp", "image/tiff", "image/bmp", "application/octet-stream"]
image_ok = {"description": "The image's bytes as uploaded; the media type is sniffed from its first bytes (application/octet-stream when none matches).",
            "headers": {"Cache-Control": {"description": "Asset ids are content hashes, so the bytes never change.", "schema": {"type": "string", "const": "private, max-age=31536000, immutable"}}},
            "content": {t: {"schema": {"type": "string", "format": "binary"}} for t in image_media}}
image_404 = problem("No such session, or no sticker of this session uses the asset as its image or mask (other sessions' assets included).")
paths["/v1/sessions/{id}/images/{asset}"] = {"parameters": [P("SessionId"), P("AssetId")],
  "get": {"operationId": "getImage", "summary": "A sticker's photo or mask, for clients that show it", "responses": dict({"200": image_ok, "404": image_404}, **errs("401", "405", "500"))},
  "head": {"operationId": "headImage", "summary": "The image's headers", "responses": dict({"200": {"description": "As GET, no body.", "headers": image_ok["headers"]}, "404": image_404}, **errs("401", "500"))}}
C["MappingAtRevision"] = {"type": "object", "required": ["revision", "sticker", "mode", "vertices", "distanceSum", "stats"], "additionalProperties": False,
  "properties": {"revision": {"$ref": "#/components/schemas/Revision"}, "sticker": {"type": "string"},
                 **{k: {"$ref": "#/components/schemas/Mapping/properties/" + k} for k in mapping["properties"]}}}
paths["/v1/texture"] = {"post": {"operationId": "textureOneShot", "summary": "One shot, no session: mesh + photos + constraint sets → textured GLB",
  "requestBody": {"required": True, "content": {"multipart/form-data": {"schema": {"type": "object", "required": ["mesh", "image", "constraints"], "properties": {
     "mesh": {"description": "The mesh file (its part's filename is the format hint).", "type": "string", "format": "binary"},
     "image": {"description": "One photo per sticker, painted in order.", "type": "array", "items": {"type": "string", "format": "binary"}},
     "constraints": {"description": "One constraint set (constraints.schema.json) per image, paired in order.", "type": "array", "items": {"type": "string"}},
     "atlas_size": {"type": "integer"}, "mode": {"description": "Overrides every set's mode (default: the set's, else affine).", "type": "string", "enum": ["affine", "similarity", "global-affine", "global-perspective"]},
     "draco": {"type": "string", "enum": ["0", "1", "true"]}}},
     "encoding": {"constraints": {"contentType": "application/json"}}}}},
  "responses": dict({"200": {"description": "GLB.", "headers": {"X-Painted-Texels": {"schema": {"type": "integer"}}}, "content": {"model/gltf-binary": {"schema": {"type": "string", "format": "binary"}}}},
                     "415": problem("The body is not multipart/form-data."),
                     "400": problem("Malformed: multipart/form-data without a boundary or with one over 70 characters, a broken part, a missing mesh, image or constraints part, a bad constraint set or mesh file.")}, **errs("401", "405", "413", "422", "500"))}}
paths["/v1/demo"] = {"get": {"operationId": "getDemo", "summary": "The demo session's id (where the web client goes when its page has no ?session=)",
  "responses": dict({"200": {"description": "The demo session.", "content": {"application/json": {"schema": {"$ref": "#/components/schemas/DemoSession"}}}},
                     "404": problem("This server has no demo session (started with --no-demo).")}, **errs("401", "405"))}}
C["DemoSession"] = {"type": "object", "required": ["session"], "additionalProperties": False, "properties": {"session": {"$ref": "#/components/schemas/SessionId"}}}
paths["/v1/openapi.json"] = {"get": {"operationId": "getOpenApi", "summary": "This document", "responses": dict({"200": {"description": "OpenAPI 3.1.", "content": {"application/json": {"schema": {"type": "object"}}}}}, **errs("401", "404"))}}
text = lambda d: {"description": d, "content": {"text/plain": {"schema": {"type": "string"}}}}
paths["/healthz"] = {"get": {"operationId": "healthz", "summary": "Liveness", "description": "Answered by the transport itself, never queued behind the application's handlers. GET and HEAD only (else 405).", "security": [], "responses": {"200": text("\"ok\\n\""), "405": R("MethodNotAllowed")}}}
paths["/readyz"] = {"get": {"operationId": "readyz", "summary": "Readiness: the store answers", "security": [], "responses": {"200": text("\"ready\\n\""), "503": problem("The store does not answer.")}}}
paths["/metrics"] = {"get": {"operationId": "metrics", "summary": "Prometheus metrics (text format 0.0.4)", "security": [],
  "responses": {"200": {"description": "Counters, gauges and the paint latency histogram.", "content": {"text/plain": {"schema": {"type": "string"}, "example": "# TYPE flexi_live_sessions gauge\nflexi_live_sessions 1\n"}}}}}}

doc = {"openapi": "3.1.0",
 "jsonSchemaDialect": "https://json-schema.org/draft/2020-12/schema",
 "info": {"title": "FlexiStickers texturing server", "version": "1.0.0",
   "description": "REST API of `flexistickers serve` (protocol/README.md). JSON bodies; errors are RFC 9457 problem details (application/problem+json). The live protocol is the WebSocket /v1/sessions/{id}/ws with subprotocol flexistickers.v1 (not describable in OpenAPI: see protocol/README.md and protocol/schemas/ws_*.schema.json). Every accepted edit, over REST or WebSocket, is one new revision, durable before it is acknowledged, and is broadcast to the session's WebSocket clients as a \"state\" message.",
   "license": {"name": "See the repository"}},
 "servers": [{"url": "/", "description": "The server this document was fetched from"}],
 "security": [{}, {"bearerAuth": []}],
 "tags": [],
 "paths": paths,
 "components": {"securitySchemes": {"bearerAuth": {"type": "http", "scheme": "bearer", "description": "Only when the server is started with a token (--token): then every /v1 request needs Authorization: Bearer <token>."}},
   "parameters": params, "responses": responses, "schemas": dict(sorted(C.items()))}}
del doc["tags"]
json.dump(doc, open(f"{root}/openapi.json", "w"), indent=1, ensure_ascii=False)
open(f"{root}/openapi.json", "a").write("\n")
