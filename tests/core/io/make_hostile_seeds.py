#!/usr/bin/env python3
"""Writes the hostile mesh and image inputs of the reader hardening work as fuzz seeds.

  python3 tests/core/io/make_hostile_seeds.py [OUT_DIR]  (default: tests/fuzz/seeds; writes mesh/, image/)

Every file is small (a few KB at most) and named after its defect; each one lies about a count or
size, or repeats structure, so that a reader that trusts it allocates or loops far beyond the bytes
of the file. The unit tests build the same inputs in memory (tests/core/io/*_test.cpp,
tests/core/image/image_io_test.cpp); these copies only seed a fuzz corpus.

With --big DIR it also writes full-size versions of the repetition cases (megabytes, for measuring
time and memory with /usr/bin/time -v, never checked in).
"""

import json
import os
import struct
import sys
import zlib


def glb(doc, binary=b""):
    doc = dict(doc)
    if binary:
        doc.setdefault("buffers", [{"byteLength": len(binary)}])
    text = json.dumps(doc, separators=(",", ":")).encode()
    text += b" " * (-len(text) % 4)
    binary += b"\0" * (-len(binary) % 4)
    chunks = struct.pack("<I", len(text)) + b"JSON" + text
    if binary:
        chunks += struct.pack("<I", len(binary)) + b"BIN\0" + binary
    return b"glTF" + struct.pack("<II", 2, 12 + len(chunks)) + chunks


TRIANGLE = struct.pack("<9f", 0, 0, 0, 1, 0, 0, 0, 1, 0)  # 3 float VEC3 positions
INDICES = struct.pack("<3I", 0, 1, 2)


def triangle_doc(accessors, primitive, views=None):
    return {
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0}],
        "meshes": [{"primitives": [primitive]}],
        "accessors": accessors,
        "bufferViews": views if views is not None else [
            {"buffer": 0, "byteLength": 36}, {"buffer": 0, "byteOffset": 36, "byteLength": 12}],
    }


POSITION = {"bufferView": 0, "componentType": 5126, "type": "VEC3", "count": 3}


def gltf_seeds():
    s = {}
    # The reported defect: a 520-byte GLB whose index accessor has no bufferView (all zeros by the
    # spec) and claims 300 million elements, within 3 * max_faces + 2.
    s["gltf_indices_300M_without_bufferview.glb"] = glb(triangle_doc(
        [POSITION, {"componentType": 5125, "type": "SCALAR", "count": 300000000}],
        {"attributes": {"POSITION": 0}, "indices": 1}), TRIANGLE + INDICES)
    # The same count with a 12-byte bufferView behind it.
    s["gltf_indices_300M_in_12_byte_bufferview.glb"] = glb(triangle_doc(
        [POSITION, {"bufferView": 1, "componentType": 5125, "type": "SCALAR", "count": 300000000}],
        {"attributes": {"POSITION": 0}, "indices": 1}), TRIANGLE + INDICES)
    # POSITION claiming 49 million vertices (under max_vertices) with no / a 36-byte bufferView.
    s["gltf_position_49M_without_bufferview.glb"] = glb(triangle_doc(
        [{"componentType": 5126, "type": "VEC3", "count": 49000000}], {"attributes": {"POSITION": 0}}),
        TRIANGLE + INDICES)
    s["gltf_position_49M_in_36_byte_bufferview.glb"] = glb(triangle_doc(
        [{"bufferView": 0, "componentType": 5126, "type": "VEC3", "count": 49000000}],
        {"attributes": {"POSITION": 0}}), TRIANGLE + INDICES)
    # NORMAL and TEXCOORD_0 claiming more elements than POSITION has, without data.
    s["gltf_normal_count_beyond_position.glb"] = glb(triangle_doc(
        [POSITION, {"componentType": 5126, "type": "VEC3", "count": 3000000}],
        {"attributes": {"POSITION": 0, "NORMAL": 1}}), TRIANGLE + INDICES)
    # Offsets and strides near 2^63, and a buffer whose byteLength exceeds its data URI.
    s["gltf_huge_byte_offset_and_stride.glb"] = glb(triangle_doc(
        [{"bufferView": 0, "byteOffset": 9223372036854775000, "componentType": 5126, "type": "VEC3", "count": 3},
         {"bufferView": 1, "componentType": 5125, "type": "SCALAR", "count": 3}],
        {"attributes": {"POSITION": 0}, "indices": 1},
        [{"buffer": 0, "byteLength": 36, "byteStride": 9223372036854775000},
         {"buffer": 0, "byteOffset": 36, "byteLength": 12}]), TRIANGLE + INDICES)
    doc = triangle_doc([POSITION], {"attributes": {"POSITION": 0}})
    doc["buffers"] = [{"byteLength": 1 << 40, "uri": "data:application/octet-stream;base64,AAAA"}]
    s["gltf_data_uri_shorter_than_byte_length.gltf"] = json.dumps(doc).encode()
    # A chain of nodes, each the only child of the previous one (200,000 overflowed the stack of
    # the recursive walk; the seed is short, the unit test builds the long one).
    s["gltf_node_chain_300.glb"] = glb(node_chain(300), TRIANGLE + INDICES)
    s["gltf_many_scenes_sharing_one_tree.glb"] = glb(shared_tree(scenes=150, nodes=100), TRIANGLE + INDICES)
    s["gltf_many_empty_scenes_many_nodes.glb"] = glb(empty_scenes(scenes=300, nodes=300), TRIANGLE + INDICES)
    s["gltf_many_primitives_one_accessor.glb"] = glb(many_primitives(primitives=80, nodes=20), TRIANGLE + INDICES)
    return s


def node_chain(n):
    nodes = [{"children": [i + 1]} for i in range(n - 1)] + [{"mesh": 0}]
    return {"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}], "nodes": nodes,
            "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1}]}],
            "accessors": [POSITION, {"bufferView": 1, "componentType": 5125, "type": "SCALAR", "count": 3}],
            "bufferViews": [{"buffer": 0, "byteLength": 36}, {"buffer": 0, "byteOffset": 36, "byteLength": 12}]}


def shared_tree(scenes, nodes):
    # Node 0 has every other node as a child; every scene lists node 0: scenes x nodes visits.
    doc = node_chain(1)
    doc["nodes"] = [{"children": list(range(1, nodes)), "mesh": 0}] + [{} for _ in range(nodes - 1)]
    doc["scenes"] = [{"nodes": [0]} for _ in range(scenes)]
    del doc["scene"]  # every scene is walked
    return doc


def empty_scenes(scenes, nodes):
    doc = node_chain(1)
    doc["nodes"] = [{"mesh": 0}] + [{} for _ in range(nodes - 1)]
    doc["scenes"] = [{"nodes": [0]}] + [{"nodes": []} for _ in range(scenes - 1)]
    del doc["scene"]
    return doc


def many_primitives(primitives, nodes):
    # One mesh whose primitives all use the same accessors, used by many nodes.
    doc = node_chain(1)
    doc["meshes"] = [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1}] * primitives}]
    doc["nodes"] = [{"mesh": 0} for _ in range(nodes)]
    doc["scenes"] = [{"nodes": list(range(nodes))}]
    return doc


# --------------------------------------------------------------------------------------------
# Draco. Headers written by hand (bitstream 2.2): "DRACO", version, encoder type (1 = mesh),
# method (0 = sequential, 1 = edgebreaker), flags; then the connectivity counts as varints.

def varint(v):
    out = b""
    while True:
        b = v & 0x7F
        v >>= 7
        if v:
            out += bytes([b | 0x80])
        else:
            return out + bytes([b])


def draco_edgebreaker(vertices, faces):
    # traversal 0 (standard), vertices, faces, 0 attribute data, symbols = faces, 0 split symbols,
    # then a little of nothing: the decoder allocates its corner table from the counts first.
    return (b"DRACO\x02\x02\x01\x01\x00\x00" + b"\x00" + varint(vertices) + varint(faces) + b"\x00" +
            varint(faces) + varint(0) + b"\x00" * 32)


def draco_sequential(points, faces=1):
    # num_faces, num_points, connectivity method 1 (raw indices, uint32 for so many points) and one
    # face, then one attribute decoder with one float VEC3 POSITION attribute and no values.
    return (b"DRACO\x02\x02\x01\x00\x00\x00" + varint(faces) + varint(points) + b"\x01" +
            struct.pack("<3I", 0, 1, 2) * faces +
            b"\x01" + varint(1) + b"\x00\x09\x03\x00" + varint(0) + b"\x00" * 16)


def draco_seeds():
    s = {}
    s["draco_edgebreaker_declares_90M_faces.drc"] = draco_edgebreaker(45000000, 90000000)
    s["draco_edgebreaker_declares_1G_faces.drc"] = draco_edgebreaker(1000000000, 1400000000)
    s["draco_sequential_declares_4G_points.drc"] = draco_sequential(0xFFFFFFFF)
    s["draco_sequential_declares_40M_points.drc"] = draco_sequential(40000000)
    drc = draco_edgebreaker(45000000, 90000000)
    doc = {"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
           "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1, "extensions": {
               "KHR_draco_mesh_compression": {"bufferView": 0, "attributes": {"POSITION": 0}}}}]}],
           "accessors": [{"componentType": 5126, "type": "VEC3", "count": 45000000},
                         {"componentType": 5125, "type": "SCALAR", "count": 270000000}],
           "bufferViews": [{"buffer": 0, "byteLength": len(drc)}],
           "extensionsUsed": ["KHR_draco_mesh_compression"], "extensionsRequired": ["KHR_draco_mesh_compression"]}
    s["gltf_draco_declares_90M_faces.glb"] = glb(doc, drc)
    return s


# --------------------------------------------------------------------------------------------
# Text formats.

def text_seeds():
    s = {}
    s["ply_binary_declares_2G_vertices.ply"] = (
        b"ply\nformat binary_little_endian 1.0\nelement vertex 2000000000\nproperty float x\n"
        b"property float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n")
    s["ply_binary_face_list_count_4G.ply"] = (
        b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
        b"property float z\nelement face 1\nproperty list uint int vertex_indices\nend_header\n" + TRIANGLE +
        struct.pack("<I", 0xFFFFFFFF) + INDICES)
    s["ply_ascii_skipped_list_count_4G.ply"] = (
        b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
        b"property list uint float junk\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n"
        b"0 0 0 4294967295 1\n1 0 0 0\n0 1 0 0\n3 0 1 2\n")
    s["off_declares_2G_vertices.off"] = b"OFF\n2000000000 1 0\n0 0 0\n"
    s["off_face_declares_2G_corners.off"] = b"OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n2000000000 0 1 2\n"
    s["obj_nonconvex_polygon_400_corners.obj"] = comb_obj(200, 1)
    return s


def comb_obj(teeth, faces):
    # A comb: `teeth` spikes and a base, so 2 * teeth + 2 corners, not convex, not
    # self-intersecting; `faces` copies of the same face, reusing one set of vertices.
    vs, corners = [], []
    for i in range(teeth):
        vs.append((2 * i, 0))
        vs.append((2 * i + 1, 10 + (i % 7)))
    vs.append((2 * teeth, -5 - 0.5))
    vs.append((-1, -5))
    text = "".join("v %g %g 0\n" % v for v in vs)
    face = "f " + " ".join(str(i + 1) for i in range(len(vs))) + "\n"
    return (text + face * faces).encode()


# --------------------------------------------------------------------------------------------
# Images: headers that claim far more pixels than the file holds.

def png_chunk(kind, data):
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)


def png(width, height, bit_depth=8, colour=6, idat=b""):
    return (b"\x89PNG\r\n\x1a\n" + png_chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, bit_depth, colour, 0, 0, 0))
            + png_chunk(b"IDAT", idat) + png_chunk(b"IEND", b""))


def jpeg_sof_only(width, height):
    # SOI, a baseline SOF0 with 3 components, and EOI: no tables, no scan.
    sof = struct.pack(">BBHBHHB", 0xFF, 0xC0, 17, 8, height, width, 3) + bytes([1, 0x22, 0, 2, 0x11, 1, 3, 0x11, 1])
    return b"\xff\xd8" + sof + b"\xff\xd9"


def tiff_gray(width, height, strip_bytes):
    # Baseline little-endian TIFF, 8-bit gray, one uncompressed strip of `strip_bytes` bytes.
    entries = [(256, 4, width), (257, 4, height), (258, 3, 8), (259, 3, 1), (262, 3, 1), (273, 4, 0),
               (277, 3, 1), (278, 4, height), (279, 4, strip_bytes)]
    data_offset = 8 + 2 + 12 * len(entries) + 4
    out = b"II*\0" + struct.pack("<IH", 8, len(entries))
    for tag, kind, value in entries:
        value = data_offset if tag == 273 else value
        out += struct.pack("<HHIHH" if kind == 3 else "<HHII", tag, kind, 1, value, *((0,) if kind == 3 else ()))
    return out + struct.pack("<I", 0) + b"\0" * strip_bytes


def jpeg_gray(width, height, data_bytes):
    # A complete baseline grayscale JPEG (flat quantisation, Huffman tables of one 1-bit code each:
    # DC difference 0, end of block) whose entropy-coded data holds data_bytes * 4 blocks, whatever
    # the frame claims.
    def segment(marker, payload):
        return bytes([0xFF, marker]) + struct.pack(">H", len(payload) + 2) + payload
    one_code = bytes([1] + [0] * 15) + b"\0"
    return (b"\xff\xd8" + segment(0xDB, b"\0" + b"\x01" * 64) +
            segment(0xC0, struct.pack(">BHHB", 8, height, width, 1) + b"\x01\x11\x00") +
            segment(0xC4, b"\x00" + one_code) + segment(0xC4, b"\x10" + one_code) +
            segment(0xDA, b"\x01\x01\x00\x00\x3f\x00") + b"\0" * data_bytes + b"\xff\xd9")


def image_seeds():
    s = {}
    s["png_16384x16384_rgba_truncated.png"] = png(16384, 16384, idat=zlib.compress(b"\0" * 1000)[:40])
    s["png_16384x16384_rgba_tiny_idat.png"] = png(16384, 16384, idat=zlib.compress(b"\0" * 65537 * 4))
    s["jpeg_16384x16384_header_only.jpg"] = jpeg_sof_only(16384, 16384)
    s["jpeg_16384x16384_gray_64_data_bytes.jpg"] = jpeg_gray(16384, 16384, 64)
    s["tiff_16384x16384_gray_10_byte_strip.tif"] = tiff_gray(16384, 16384, 10)
    return s


def main():
    args = sys.argv[1:]
    big = None
    if "--big" in args:
        i = args.index("--big")
        big = args[i + 1]
        del args[i:i + 2]
    out = args[0] if args else os.path.join(os.path.dirname(__file__), "..", "..", "fuzz", "seeds")
    groups = {"mesh": {**gltf_seeds(), **draco_seeds(), **text_seeds()}, "image": image_seeds()}
    for group, files in groups.items():
        os.makedirs(os.path.join(out, group), exist_ok=True)
        for name, data in files.items():
            assert len(data) <= 8 * 1024, (name, len(data))
            with open(os.path.join(out, group, name), "wb") as f:
                f.write(data)
    if big:
        os.makedirs(big, exist_ok=True)
        files = {
            "gltf_node_chain_200000.glb": glb(node_chain(200000), TRIANGLE + INDICES),
            "gltf_many_scenes_sharing_one_tree.glb": glb(shared_tree(scenes=20000, nodes=20000), TRIANGLE + INDICES),
            "gltf_many_empty_scenes_many_nodes.glb": glb(empty_scenes(scenes=200000, nodes=200000), TRIANGLE + INDICES),
            "gltf_many_primitives_one_accessor.glb": glb(many_primitives(primitives=4000, nodes=4000),
                                                         TRIANGLE + INDICES),
            "obj_nonconvex_polygons_10000_corners.obj": comb_obj(4999, 40),
        }
        for name, data in files.items():
            with open(os.path.join(big, name), "wb") as f:
                f.write(data)


if __name__ == "__main__":
    main()
