#!/usr/bin/env python3
"""A plain binary PLY reader (numpy only, no PLY library) used to check that map.ply is
readable by tools that only follow the PLY specification.

Usage: plain_ply_reader.py MAP.ply  ->  prints JSON: vertex count, property names, the
comments, the first vertex and per-property sums.
"""
import json
import sys

import numpy as np

PLY_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1",
    "short": "i2", "int16": "i2", "ushort": "u2", "uint16": "u2",
    "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}


def read_ply(path):
    with open(path, "rb") as f:
        if f.readline().strip() != b"ply":
            raise ValueError(f"{path}: not a PLY file")
        fmt = f.readline().decode("ascii").split()
        if fmt[:2] != ["format", "binary_little_endian"]:
            raise ValueError(f"{path}: expected binary_little_endian, got {fmt}")
        comments, fields, count = [], [], None
        while True:
            words = f.readline().decode("ascii").rstrip("\n").split(" ")
            if words[0] == "end_header":
                break
            if words[0] == "comment":
                comments.append(" ".join(words[1:]))
            elif words[0] == "element":
                if words[1] != "vertex":
                    raise ValueError(f"{path}: unexpected element {words[1]}")
                count = int(words[2])
            elif words[0] == "property":
                fields.append((words[2], "<" + PLY_TYPES[words[1]]))
        data = np.fromfile(f, dtype=np.dtype(fields), count=count)
        if data.shape[0] != count:
            raise ValueError(f"{path}: truncated, {data.shape[0]} of {count} vertices")
        return data, comments


def main():
    data, comments = read_ply(sys.argv[1])
    names = list(data.dtype.names)
    first = {n: data[n][0].item() for n in names} if len(data) else {}
    sums = {n: float(np.sum(data[n].astype(np.float64))) for n in names}
    print(json.dumps({"count": int(len(data)), "properties": names, "comments": comments,
                      "first": first, "sums": sums}))


if __name__ == "__main__":
    main()
