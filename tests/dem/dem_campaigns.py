"""Small ci-scale DEM test campaigns: the matte glass of the rig paper at a few setpoints."""


def dem_campaign(name: str, setpoints_kpa: tuple[float, ...], repeats: int) -> str:
    """Campaign TOML text."""
    sps = ", ".join(f"{p:.1f}" for p in setpoints_kpa)
    return (f'name = "{name}"\n[rig]\ngrain_type = "glass, matte"\ngrain_diameter_mm = 2.5\nroughness_rms_um = 0.458\n'
            f"[pressures]\nsetpoints_kpa = [{sps}]\nrepeats = {repeats}\n")
