"""Readable output for benchmark results (the JSON form is for machines)."""


def format_result(result: dict) -> str:
    """One line per key; nested dictionaries become ``key.subkey = value`` lines."""
    lines = []

    def walk(prefix, value):
        if isinstance(value, dict):
            for key, sub in value.items():
                walk(f"{prefix}.{key}" if prefix else str(key), sub)
        elif isinstance(value, float):
            lines.append(f"{prefix:40s} {value:.4g}")
        elif isinstance(value, list) and len(str(value)) > 80:
            lines.append(f"{prefix:40s} [{len(value)} items]")
        else:
            lines.append(f"{prefix:40s} {value}")

    walk("", result)
    return "\n".join(lines)
