"""CCSDS OEM in NDM/XML (CCSDS 505.0-B) read as the KVN lines it stands for.

Each element becomes the KVN line of the same keyword, numbered with the element's own
line in the XML file, and the result goes through the KVN reader's checks
(:mod:`harness.ccsds_oem`), so both notations obey one set of rules and an error names
the XML line. ``<stateVector>`` → one ephemeris line, each segment's
``<covarianceMatrix>`` elements → one COVARIANCE_START … COVARIANCE_STOP block, its
``CX_X`` … ``CZ_DOT_Z_DOT`` elements → the lower-triangle rows.

Parsing is bounded: lxml with entities unresolved, no DTD and no network (no "billion
laughs", no external entity reaches a file or a host). Units attributes are ignored (the
schema fixes km, km/s, km/s²).

Assumptions and limitations: one ``<oem>`` root (a combined ``<ndm>`` wrapper is refused).
"""

from __future__ import annotations

from collections.abc import Iterator

from lxml import etree

__all__ = ["is_xml", "xml_oem_lines"]

_STATE = ("EPOCH", "X", "Y", "Z", "X_DOT", "Y_DOT", "Z_DOT")
_ACCEL = ("X_DDOT", "Y_DDOT", "Z_DDOT")
_AXES = ("X", "Y", "Z", "X_DOT", "Y_DOT", "Z_DOT")
# Lower triangle of the 6×6 covariance, row by row: CX_X; CY_X CY_Y; … (505.0-B annex).
_COV_ROWS = tuple(
    tuple(f"C{_AXES[i]}_{_AXES[j]}" for j in range(i + 1)) for i in range(6)
)


class _Error(ValueError):
    def __init__(self, line: int, msg: str) -> None:
        super().__init__(msg)
        self.line = line


def is_xml(lines: list[str]) -> bool:
    """True when the first non-blank line opens an XML document or element."""
    for raw in lines:
        if raw.strip():
            return raw.lstrip().startswith("<")
    return False


def xml_oem_lines(text: str, src: str, error: type[Exception]) -> list[tuple[int, str]]:
    """(XML line, KVN line) pairs of an NDM/XML OEM; malformed XML raises ``error``."""
    parser = etree.XMLParser(resolve_entities=False, no_network=True, load_dtd=False,
                             huge_tree=False, remove_comments=True)
    try:
        root = etree.fromstring(text.encode("utf-8"), parser)
    except etree.XMLSyntaxError as err:
        raise error(f"{src}:{err.lineno}: not well-formed XML: {err.msg}") from None
    try:
        return list(_oem(root))
    except _Error as err:
        raise error(f"{src}:{err.line}: {err}") from None


def _name(el: etree._Element) -> str:
    return etree.QName(el).localname


def _text(el: etree._Element) -> str:
    return " ".join((el.text or "").split())


def _kids(el: etree._Element) -> list[etree._Element]:
    return [c for c in el if isinstance(c.tag, str)]


def _oem(root: etree._Element) -> Iterator[tuple[int, str]]:
    if _name(root) != "oem":
        raise _Error(root.sourceline, f"expected an <oem> root element, got <{_name(root)}>")
    if root.get("id") != "CCSDS_OEM_VERS":
        raise _Error(root.sourceline, "the <oem> element needs id=\"CCSDS_OEM_VERS\"")
    yield root.sourceline, f"CCSDS_OEM_VERS = {root.get('version', '')}"
    parts = {_name(c): c for c in _kids(root)}
    if set(parts) != {"header", "body"}:
        raise _Error(root.sourceline, f"<oem> holds <header> and <body>, got {sorted(parts)}")
    yield from _keywords(parts["header"])
    for seg in _kids(parts["body"]):
        if _name(seg) != "segment":
            raise _Error(seg.sourceline, f"<body> holds <segment> elements, got <{_name(seg)}>")
        yield from _segment(seg)


def _keywords(block: etree._Element) -> Iterator[tuple[int, str]]:
    for el in _kids(block):
        key = _name(el)
        if key == "COMMENT":
            yield el.sourceline, f"COMMENT {_text(el)}"
        elif _kids(el):
            raise _Error(el.sourceline, f"<{key}> in <{_name(block)}> must hold a value")
        else:
            yield el.sourceline, f"{key} = {_text(el)}"


def _segment(seg: etree._Element) -> Iterator[tuple[int, str]]:
    kids = _kids(seg)
    if [_name(k) for k in kids] != ["metadata", "data"]:
        raise _Error(seg.sourceline, "a <segment> holds <metadata> then <data>")
    meta, data = kids
    yield meta.sourceline, "META_START"
    yield from _keywords(meta)
    yield meta.sourceline, "META_STOP"
    covs = []
    for el in _kids(data):
        key = _name(el)
        if key == "COMMENT":
            yield el.sourceline, f"COMMENT {_text(el)}"
        elif key == "stateVector":
            if covs:
                raise _Error(el.sourceline, "a <stateVector> after a <covarianceMatrix>: the "
                             "ephemeris data come first (5.2.4.6)")
            yield el.sourceline, _state_line(el)
        elif key == "covarianceMatrix":
            covs.append(el)
        else:
            raise _Error(el.sourceline, f"<{key}> is not an OEM <data> element")
    if covs:
        yield covs[0].sourceline, "COVARIANCE_START"
        for c in covs:
            yield from _covariance(c)
        yield covs[-1].sourceline, "COVARIANCE_STOP"


def _values(el: etree._Element) -> dict[str, tuple[int, str]]:
    out: dict[str, tuple[int, str]] = {}
    for c in _kids(el):
        key = _name(c)
        if key in out:
            raise _Error(c.sourceline, f"<{key}> given twice in <{_name(el)}>")
        out[key] = (c.sourceline, _text(c))
    return out


def _state_line(el: etree._Element) -> str:
    v = _values(el)
    keys = _STATE + (_ACCEL if any(k in v for k in _ACCEL) else ())
    missing = [k for k in keys if k not in v]
    extra = [k for k in v if k not in keys]
    if missing or extra:
        raise _Error(el.sourceline, f"a <stateVector> holds {', '.join(keys)}; "
                     f"missing {missing or 'none'}, unknown {extra or 'none'}")
    return " ".join(v[k][1] for k in keys)


def _covariance(el: etree._Element) -> Iterator[tuple[int, str]]:
    v = _values(el)
    comments = [c for c in _kids(el) if _name(c) == "COMMENT"]
    for c in comments:
        yield c.sourceline, f"COMMENT {_text(c)}"
    v.pop("COMMENT", None)
    if "EPOCH" in v:
        yield v.pop("EPOCH")[0], f"EPOCH = {_text(el.find('EPOCH'))}"
    if "COV_REF_FRAME" in v:
        line, frame = v.pop("COV_REF_FRAME")
        yield line, f"COV_REF_FRAME = {frame}"
    for row in _COV_ROWS:
        missing = [k for k in row if k not in v]
        if missing:
            raise _Error(el.sourceline, f"<covarianceMatrix> lacks {', '.join(missing)}")
        yield v[row[-1]][0], " ".join(v.pop(k)[1] for k in row)
    if v:
        raise _Error(el.sourceline, f"<covarianceMatrix> has unknown elements {sorted(v)}")
