"""Where the package's data files (URDF, node parameters, scenarios) live."""

from pathlib import Path

PACKAGE_NAME = 'space_id'


def config_dir() -> Path:
    """Return the `config/` folder: the source tree's, else the installed share folder."""
    source = Path(__file__).resolve().parents[1] / 'config'
    if source.is_dir():
        return source
    try:
        from ament_index_python.packages import get_package_share_directory
    except ImportError as exc:  # pragma: no cover - only without ament_index_python
        raise FileNotFoundError(f'config folder not found at {source}') from exc
    return Path(get_package_share_directory(PACKAGE_NAME)) / 'config'


def scenario_path(name_or_path: str | Path) -> Path:
    """Resolve a scenario given as a path, or as a bare name under config/scenarios/."""
    path = Path(name_or_path)
    if path.is_file():
        return path
    candidate = config_dir() / 'scenarios' / f'{path.stem}.yaml'
    if path.suffix in ('', '.yaml') and path.parent == Path('.') and candidate.is_file():
        return candidate
    return path
