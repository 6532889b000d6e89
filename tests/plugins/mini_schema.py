"""A small JSON Schema (draft-07) validator for the plug-in tests: Blender's Python has no jsonschema.

Supports the keywords ccap's schemas use for PINS/SNAPPED-like files: type, const, enum, required,
properties, additionalProperties (schema), propertyNames.pattern, items (schema), minItems, maxItems,
minimum, maximum, minLength, $ref to #/definitions. Any other validating keyword raises, so a schema
change cannot pass unchecked.
"""

import re

_IGNORED = {"$schema", "$id", "title", "description", "definitions"}
_SUPPORTED = {"type", "const", "enum", "required", "properties", "additionalProperties", "propertyNames", "items",
              "minItems", "maxItems", "minimum", "maximum", "minLength", "$ref"}


def _type_ok(v, t):
    if isinstance(t, list):
        return any(_type_ok(v, x) for x in t)
    return {
        "object": lambda: isinstance(v, dict),
        "array": lambda: isinstance(v, list),
        "string": lambda: isinstance(v, str),
        "integer": lambda: (isinstance(v, int) and not isinstance(v, bool)) or (isinstance(v, float) and v.is_integer()),
        "number": lambda: isinstance(v, (int, float)) and not isinstance(v, bool),
        "boolean": lambda: isinstance(v, bool),
        "null": lambda: v is None,
    }[t]()


def validate(doc, schema, root=None, where=""):
    """Raises ValueError('POINTER: message') at the first violation."""
    root = root or schema
    unknown = set(schema) - _SUPPORTED - _IGNORED
    if unknown:
        raise NotImplementedError("mini_schema: unsupported keywords %s" % sorted(unknown))
    if "$ref" in schema:
        ref = schema["$ref"]
        if not ref.startswith("#/definitions/"):
            raise NotImplementedError("mini_schema: $ref " + ref)
        validate(doc, root["definitions"][ref[len("#/definitions/"):]], root, where)
    w = where or "/"
    if "type" in schema and not _type_ok(doc, schema["type"]):
        raise ValueError("%s: expected %s" % (w, schema["type"]))
    if "const" in schema and doc != schema["const"]:
        raise ValueError("%s: expected %r" % (w, schema["const"]))
    if "enum" in schema and doc not in schema["enum"]:
        raise ValueError("%s: expected one of %r" % (w, schema["enum"]))
    if isinstance(doc, (int, float)) and not isinstance(doc, bool):
        if "minimum" in schema and doc < schema["minimum"]:
            raise ValueError("%s: below %r" % (w, schema["minimum"]))
        if "maximum" in schema and doc > schema["maximum"]:
            raise ValueError("%s: above %r" % (w, schema["maximum"]))
    if isinstance(doc, str) and "minLength" in schema and len(doc) < schema["minLength"]:
        raise ValueError("%s: shorter than %d" % (w, schema["minLength"]))
    if isinstance(doc, list):
        if "minItems" in schema and len(doc) < schema["minItems"]:
            raise ValueError("%s: fewer than %d items" % (w, schema["minItems"]))
        if "maxItems" in schema and len(doc) > schema["maxItems"]:
            raise ValueError("%s: more than %d items" % (w, schema["maxItems"]))
        if "items" in schema:
            for i, v in enumerate(doc):
                validate(v, schema["items"], root, "%s/%d" % (where, i))
    if isinstance(doc, dict):
        for k in schema.get("required", []):
            if k not in doc:
                raise ValueError("%s/%s: missing" % (where, k))
        props = schema.get("properties", {})
        for k, v in doc.items():
            if "propertyNames" in schema and not re.search(schema["propertyNames"]["pattern"], k):
                raise ValueError("%s/%s: name does not match %s" % (where, k, schema["propertyNames"]["pattern"]))
            if k in props:
                validate(v, props[k], root, "%s/%s" % (where, k))
            elif isinstance(schema.get("additionalProperties"), dict):
                validate(v, schema["additionalProperties"], root, "%s/%s" % (where, k))
            elif schema.get("additionalProperties") is False:
                raise ValueError("%s/%s: not allowed" % (where, k))
