"""`POST /reconstruct`: one portrait (or orientation image) → 3D hair strands."""

from __future__ import annotations

import time
from typing import Annotated

from fastapi import APIRouter, Depends, File, Form, UploadFile

from hairnet.model_folder import POINTS

from ..answers.debug_images import debug_json
from ..answers.fields import (
    latent_header,
    latent_list,
    server_timing,
    summary,
    timings_ms,
    view_header,
    view_json,
)
from ..answers.json_body import answer_json
from ..answers.strand_files import BINARY_CONTENT, answer_file
from ..deps import RuntimeDep, SettingsDep, TicketDep
from ..flow import deliver, prepare
from ..flow.offload import in_thread, run_jobs, together
from ..inference.strand_jobs import StrandJob, StrandOutput
from ..schemas import DEFAULT_STRANDS, ERROR_RESPONSES, FormatName, InputKind, ReconstructResponse
from ..uploads import check_strands, parse_view, read_upload, strict_reconstruct_form

router = APIRouter(tags=["reconstruct"])


@router.post(
    "/reconstruct",
    summary="Reconstruct 3D hair strands from one portrait",
    response_model=ReconstructResponse,
    dependencies=[Depends(strict_reconstruct_form)],
    responses={
        200: {
            "description": "JSON (format=json) or a strand file (other formats).",
            "content": BINARY_CONTENT,
        },
        **ERROR_RESPONSES,
    },
)
async def reconstruct(
    runtime: RuntimeDep,
    settings: SettingsDep,
    ticket: TicketDep,
    image: Annotated[
        UploadFile,
        File(description="Portrait (JPEG, PNG, WebP), or a SPEC §5 PNG with input=orientation."),
    ],
    mask: Annotated[
        UploadFile | None, File(description="Optional hair mask, same size as the photo.")
    ] = None,
    strands: Annotated[
        int, Form(description="Strands to grow (1 … max_strands; about 1K–30K).")
    ] = DEFAULT_STRANDS,
    format: Annotated[FormatName, Form(description="Answer format.")] = "json",
    refine: Annotated[
        bool, Form(description="Smoothing and curvature detail (paper §3.4).")
    ] = True,
    debug: Annotated[bool, Form(description="Add base64 PNGs of the stages (JSON).")] = False,
    input: Annotated[
        InputKind, Form(description="`orientation`: the upload is a SPEC §5 PNG.")
    ] = "photo",
    bust: Annotated[bool, Form(description="Add the bust mesh (glb, usd).")] = False,
    fit: Annotated[
        bool | None,
        Form(
            description="Fit the visible strands to the input's hair region and direction "
            "field in its view (docs/SERVICE.md, Fitting). Default: fitted when the view "
            "is known (a photo's head pose, `view` with input=orientation) or read by the "
            "model's view head (an orientation image without `view`); a model without a "
            "view head fits such an image only with fit=true, in a view searched for "
            "from its label, which on validation renders made answers worse."
        ),
    ] = None,
    mirror: Annotated[
        bool | None,
        Form(
            description="Average the strands with those the network gives the mirror image, "
            "mirrored back (docs/SERVICE.md, Mirror averaging): a lower error for one more "
            "encoder, decoder and 32×32 strand-decoder pass. Default: the service's "
            "`HAIRNET_MIRROR_AVERAGE` (on)."
        ),
    ] = None,
    view: Annotated[
        str | None,
        Form(
            description="With input=orientation: the SPEC §4 view it was seen from, a JSON "
            'object {"rx", "ry", "rz" (degrees), "tx", "ty", "tz" (metres)} or six '
            "comma-separated numbers in that order; without it the model's view head "
            "reads it from the network's code and the label (or, without a head, it is "
            "searched for from the label). Photos use their estimated head pose."
        ),
    ] = None,
):
    t_start = time.perf_counter()
    ticket.check("read")  # the body is in: a slow upload may have used up the deadline
    check_strands(strands, settings)
    given_view = parse_view(view, input)
    head = runtime.model.view_head
    unseen = input == "orientation" and given_view is None  # its view must be estimated
    if fit is None:  # fitted where the view is known or read by the model's view head
        fit = not unseen or head is not None
    data = await read_upload(image, "image", settings)
    mask_data = await read_upload(mask, "mask", settings)
    wants_view = fit or debug
    # the view head reads the view from the input's code (in the model worker); without
    # one, it is searched for from the label alone, beside the network
    read_view = wants_view and unseen and head is not None
    estimate = wants_view and unseen and head is None
    prepared, grid = await in_thread(
        ticket, prepare.prepare_job, runtime, data, mask_data, input, settings, debug, strands,
        given_view, wants_view and not estimate, pool=runtime.stages, stage="preprocess",
    )  # fmt: skip

    async def model() -> tuple[StrandOutput, float]:
        t_queue = time.perf_counter()
        job = StrandJob(
            image=prepared.image,
            grid=grid,
            read_view=read_view,
            mirror_average=settings.mirror_average if mirror is None else mirror,
        )
        (out,) = await run_jobs(runtime, [job], ticket)
        return out, time.perf_counter() - t_queue

    if fit or estimate:  # what the fitting reads of the input alone, beside the network
        (out, t_model), _ = await together(
            model(),
            in_thread(
                ticket, prepare.fit_ahead, prepared, runtime.model.bust, estimate, fit,
                pool=runtime.stages, stage="preprocess",
            ),
        )  # fmt: skip
    else:
        out, t_model = await model()
    if read_view:
        prepared.view, prepared.view_source = out.view, "network"
    target = deliver.FitTarget.of(prepared) if fit else None
    answer = await in_thread(
        ticket, deliver.deliver, runtime, out, grid, refine, format, bust, target, prepared,
        pool=runtime.stages, stage="reconstruct",
    )  # fmt: skip
    timings = {**prepared.timings}
    timings["queue"] = max(t_model - sum(out.timings.values()), 0.0)
    timings |= out.timings
    if fit:
        timings["fit"] = answer.fit_s
    timings["reconstruct"] = answer.reconstruct_s
    timings["export"] = answer.export_s
    timings["total"] = time.perf_counter() - t_start
    runtime.metrics.stages({k: v for k, v in timings.items() if k != "total"})
    ms = timings_ms(timings)
    headers = {
        "X-Strand-Count": str(grid.count),
        "X-Points-Per-Strand": str(POINTS),
        "X-Batch-Size": str(out.batch_size),
        "Server-Timing": server_timing(ms),
        "X-Fit": "true" if fit else "false",
    }
    if prepared.view is not None:
        headers["X-View"] = view_header(prepared.view)
    if format != "json":  # the codes as headers; a JSON answer has them as fields
        f = runtime.formats[format]
        headers["X-Latent"] = latent_header(out.latent)
        if out.mirror_latent is not None:
            headers["X-Mirror-Latent"] = latent_header(out.mirror_latent)
        return await answer_file(runtime, ticket, answer.payload, f.media_type, f.filename, headers)
    content = {
        **summary(runtime.version, grid.count, grid.height, grid.width, ms),
        "latent": latent_list(out.latent),
        "mirror_latent": None if out.mirror_latent is None else latent_list(out.mirror_latent),
        "strands": answer.payload,
        "fit": fit,
        "view": view_json(prepared.view, prepared.view_source),
        "debug": debug_json(
            None if prepared.debug is None else {**prepared.debug, **(answer.pngs or {})}
        ),
    }
    return await answer_json(runtime, ticket, content, headers)
