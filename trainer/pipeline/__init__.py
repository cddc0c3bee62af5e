"""The stage runner behind `nerfoot train`: capture -> masks -> poses -> ... -> bundle.

Stages are small units (`trainer.pipeline.stage.Stage`) named in an ordered registry
(`trainer.pipeline.registry.STAGES`). The runner (`trainer.pipeline.runner.run_pipeline`)
hashes what each stage reads, skips a stage whose inputs and outputs are unchanged, writes
a log into the work folder, and returns a summary of what ran.

How to add a stage
------------------
1. Write a class deriving from `Stage` in your own package, for example
   `trainer/footprint/stage.py`::

       class FootprintSettings(Settings):       # frozen, unknown keys refused
           '''How the footprint is read off the field.'''

           grid: int = Field(default=128, description="cells along the box's longer side")

       PROFILES = {"quick": FootprintSettings(), "full": FootprintSettings(grid=256)}

       class FootprintStage(Stage[FootprintSettings]):
           '''Footprint polygon from the trained field.'''

           name = "footprint"
           needs = ("poses", "nerf")            # upstream stages: their outputs are hashed in
           capture_inputs = ("scale",)          # parts of the capture it reads (see CAPTURE_INPUTS)
           outputs = ("footprint.json",)        # files/folders under the work folder
           version = 1                          # bump when the algorithm's results change
           settings_model = FootprintSettings   # its settings; defaults are what the code uses
           profiles = PROFILES                  # an instance of it per profile (hashed)

           def run(self, ctx: StageContext[FootprintSettings]) -> dict[str, float | int | str]:
               grid = ctx.settings.grid
               ...
               ctx.write_json("footprint.json", {...})       # atomic
               return {"area_m2": area}                       # quality figures for --json

2. Add ONE line to `STAGES` in `trainer/pipeline/registry.py`, at its place in the order:
   `"footprint": "trainer.footprint.stage:FootprintStage",`.

Every output must be written atomically (`ctx.write_json`, `ctx.write_text`,
`ctx.output_dir`, or `nerfoot.atomic`), so an interrupted run leaves no half-written file;
the runner re-runs a stage whose recorded outputs are missing or changed.
"""
