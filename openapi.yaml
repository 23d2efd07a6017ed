openapi: 3.1.0
info:
  title: HairNet
  summary: Single-view 3D hair reconstruction (HairNet, ECCV 2018) over HTTP.
  version: 0.1.0
paths:
  /healthz:
    get:
      tags:
      - health
      summary: 'Liveness: the process answers'
      operationId: healthz_healthz_get
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Health'
  /readyz:
    get:
      tags:
      - health
      summary: 'Readiness: the model is loaded and warmed up'
      operationId: readyz_readyz_get
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Readiness'
        '503':
          description: Loading or draining.
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Readiness'
  /v1/model:
    get:
      tags:
      - health
      summary: 'The loaded model: version, configuration, file hashes'
      operationId: model_info_v1_model_get
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ModelDescription'
        '401':
          description: Missing or wrong API key.
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '503':
          description: Overloaded or shutting down; Retry-After.
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
  /reconstruct:
    post:
      tags:
      - reconstruct
      summary: Reconstruct 3D hair strands from one portrait
      operationId: reconstruct_reconstruct_post
      requestBody:
        content:
          multipart/form-data:
            schema:
              $ref: '#/components/schemas/Body_reconstruct_reconstruct_post'
        required: true
      responses:
        '200':
          description: JSON (format=json) or a strand file (other formats).
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ReconstructResponse'
            application/x-npz:
              schema:
                type: string
                format: binary
            model/gltf-binary:
              schema:
                type: string
                format: binary
            application/octet-stream:
              schema:
                type: string
                format: binary
            application/zip:
              schema:
                type: string
                format: binary
        '400':
          description: Malformed upload.
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '401':
          description: Missing or wrong API key.
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '413':
          description: Body or image too large.
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '415':
          description: Unsupported content or image type.
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '422':
          description: Invalid parameter or unusable image.
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '503':
          description: Overloaded or shutting down; Retry-After.
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '504':
          description: Deadline passed.
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
  /interpolate:
    post:
      tags:
      - interpolate
      summary: Blend hairstyles through their latent codes
      operationId: interpolate_interpolate_post
      requestBody:
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/InterpolateRequest'
          multipart/form-data:
            schema:
              properties:
                images:
                  items:
                    type: string
                    format: binary
                  type: array
                latents:
                  type: string
                  description: JSON list of latent codes.
                mirror_latents:
                  type: string
                  description: JSON list of the latents' mirror codes (their answers' `mirror_latent`).
                weights:
                  type: string
                  description: JSON list of weights.
                corners:
                  type: string
                  description: JSON [s, t].
                steps:
                  type: integer
                strands:
                  type: integer
                  default: 1024
                format:
                  type: string
                  enum:
                  - json
                  - npz
                  - glb
                  - data
                  - hair
                  - usd
                refine:
                  type: boolean
                  default: true
                fit:
                  type: boolean
                  description: 'Frames that are one image''s own hairstyle (its weight 1) are fitted to
                    that image in its view (docs/SERVICE.md, Fitting). Default: true; false for input=orientation
                    with a model without a view head, whose views would be searched for from the labels
                    alone.'
                bust:
                  type: boolean
                  default: false
                mirror:
                  type: boolean
                  description: 'Mirror-average the images'' answers as /reconstruct''s `mirror` does.
                    Default: the service''s `HAIRNET_MIRROR_AVERAGE` (on).'
                input:
                  type: string
                  enum:
                  - photo
                  - orientation
                  default: photo
              type: object
        required: true
      responses:
        '200':
          description: JSON frames, a strand file (one frame) or a ZIP of files.
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/InterpolateResponse'
            application/x-npz:
              schema:
                type: string
                format: binary
            model/gltf-binary:
              schema:
                type: string
                format: binary
            application/octet-stream:
              schema:
                type: string
                format: binary
            application/zip:
              schema:
                type: string
                format: binary
        '400':
          description: Malformed upload.
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '401':
          description: Missing or wrong API key.
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '413':
          description: Body or image too large.
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '415':
          description: Unsupported content or image type.
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '422':
          description: Invalid parameter or unusable image.
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '503':
          description: Overloaded or shutting down; Retry-After.
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
        '504':
          description: Deadline passed.
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorResponse'
  /metrics:
    get:
      tags:
      - metrics
      summary: Prometheus metrics
      operationId: metrics_metrics_get
      responses:
        '200':
          description: Prometheus text format.
          content:
            text/plain: {}
components:
  schemas:
    BatchingInfo:
      properties:
        workers:
          type: integer
          title: Workers
        max_batch:
          type: integer
          title: Max Batch
        max_wait_ms:
          type: number
          title: Max Wait Ms
        queue_size:
          type: integer
          title: Queue Size
        request_timeout_s:
          type: number
          title: Request Timeout S
      type: object
      required:
      - workers
      - max_batch
      - max_wait_ms
      - queue_size
      - request_timeout_s
      title: BatchingInfo
    Body_reconstruct_reconstruct_post:
      properties:
        image:
          type: string
          format: binary
          contentMediaType: application/octet-stream
          title: Image
          description: Portrait (JPEG, PNG, WebP), or a SPEC §5 PNG with input=orientation.
        mask:
          anyOf:
          - type: string
            format: binary
            contentMediaType: application/octet-stream
          - type: 'null'
          title: Mask
          description: Optional hair mask, same size as the photo.
        strands:
          type: integer
          title: Strands
          description: Strands to grow (1 … max_strands; about 1K–30K).
          default: 1024
        format:
          type: string
          enum:
          - json
          - npz
          - glb
          - data
          - hair
          - usd
          title: Format
          description: Answer format.
          default: json
        refine:
          type: boolean
          title: Refine
          description: Smoothing and curvature detail (paper §3.4).
          default: true
        debug:
          type: boolean
          title: Debug
          description: Add base64 PNGs of the stages (JSON).
          default: false
        input:
          type: string
          enum:
          - photo
          - orientation
          title: Input
          description: '`orientation`: the upload is a SPEC §5 PNG.'
          default: photo
        bust:
          type: boolean
          title: Bust
          description: Add the bust mesh (glb, usd).
          default: false
        fit:
          anyOf:
          - type: boolean
          - type: 'null'
          title: Fit
          description: 'Fit the visible strands to the input''s hair region and direction field in its
            view (docs/SERVICE.md, Fitting). Default: fitted when the view is known (a photo''s head pose,
            `view` with input=orientation) or read by the model''s view head (an orientation image without
            `view`); a model without a view head fits such an image only with fit=true, in a view searched
            for from its label, which on validation renders made answers worse.'
        mirror:
          anyOf:
          - type: boolean
          - type: 'null'
          title: Mirror
          description: 'Average the strands with those the network gives the mirror image, mirrored back
            (docs/SERVICE.md, Mirror averaging): a lower error for one more encoder, decoder and 32×32
            strand-decoder pass. Default: the service''s `HAIRNET_MIRROR_AVERAGE` (on).'
        view:
          anyOf:
          - type: string
          - type: 'null'
          title: View
          description: 'With input=orientation: the SPEC §4 view it was seen from, a JSON object {"rx",
            "ry", "rz" (degrees), "tx", "ty", "tz" (metres)} or six comma-separated numbers in that order;
            without it the model''s view head reads it from the network''s code and the label (or, without
            a head, it is searched for from the label). Photos use their estimated head pose.'
      type: object
      required:
      - image
      title: Body_reconstruct_reconstruct_post
    DebugImages:
      properties:
        mask:
          anyOf:
          - type: string
          - type: 'null'
          title: Mask
          description: Hair mask at the photo's own resolution.
        orientation:
          type: string
          title: Orientation
          description: The orientation image, false colour.
        orientation_bgr8:
          anyOf:
          - type: string
          - type: 'null'
          title: Orientation Bgr8
          description: The 256×256 network input as the official tools store it (BGR).
        overlay:
          anyOf:
          - type: string
          - type: 'null'
          title: Overlay
          description: Mask, orientation and bust over the photo.
        strands:
          anyOf:
          - type: string
          - type: 'null'
          title: Strands
          description: Orientation glyphs over the head crop.
        strands_over_input:
          anyOf:
          - type: string
          - type: 'null'
          title: Strands Over Input
          description: The answer's strands drawn in the view over the input's colours.
        strands_over_photo:
          anyOf:
          - type: string
          - type: 'null'
          title: Strands Over Photo
          description: The answer's strands drawn in the view over the photo's crop.
      type: object
      required:
      - orientation
      title: DebugImages
      description: Base64-encoded PNGs.
    ErrorDetail:
      properties:
        code:
          type: string
          title: Code
          description: Fixed machine-readable code, e.g. `invalid_parameter`.
        message:
          type: string
          title: Message
          description: What went wrong, for a person.
      type: object
      required:
      - code
      - message
      title: ErrorDetail
    ErrorResponse:
      properties:
        error:
          $ref: '#/components/schemas/ErrorDetail'
      type: object
      required:
      - error
      title: ErrorResponse
      description: Every error answer has this shape.
    Frame:
      properties:
        weights:
          items:
            type: number
          type: array
          title: Weights
          description: Weight of each input hairstyle in this frame.
        latent:
          items:
            type: number
          type: array
          title: Latent
        mirror_latent:
          anyOf:
          - items:
              type: number
            type: array
          - type: 'null'
          title: Mirror Latent
          description: The blend of the mirror codes, for a mirror-averaged frame.
        strands:
          items:
            items:
              items:
                type: number
              type: array
            type: array
          type: array
          title: Strands
      type: object
      required:
      - weights
      - latent
      - strands
      title: Frame
    Grid:
      properties:
        height:
          type: integer
          title: Height
          description: Rows H of the upsampled scalp grid (v, back → front).
        width:
          type: integer
          title: Width
          description: Columns W (u, −x → +x).
      type: object
      required:
      - height
      - width
      title: Grid
    Health:
      properties:
        status:
          type: string
          const: ok
          title: Status
          default: ok
      type: object
      title: Health
    InterpolateResponse:
      properties:
        model_version:
          type: string
          title: Model Version
        strand_count:
          type: integer
          title: Strand Count
        points_per_strand:
          type: integer
          title: Points Per Strand
        point_count:
          type: integer
          title: Point Count
        grid:
          $ref: '#/components/schemas/Grid'
        timings:
          additionalProperties:
            type: number
          type: object
          title: Timings
        frames:
          items:
            $ref: '#/components/schemas/Frame'
          type: array
          title: Frames
      type: object
      required:
      - model_version
      - strand_count
      - points_per_strand
      - point_count
      - grid
      - timings
      - frames
      title: InterpolateResponse
      description: '`POST /interpolate` with `format=json`.'
    ModelDescription:
      properties:
        name:
          type: string
          title: Name
        version:
          type: string
          title: Version
        precision:
          type: string
          enum:
          - fp32
          - int8
          title: Precision
        feature_channels:
          type: integer
          title: Feature Channels
          description: C of the strand features (N, C, 32, 32).
        latent_dim:
          type: integer
          title: Latent Dim
          description: Length of the latent code z.
        points_per_strand:
          type: integer
          title: Points Per Strand
        max_strands:
          type: integer
          title: Max Strands
        formats:
          items:
            type: string
          type: array
          title: Formats
        config:
          additionalProperties: true
          type: object
          title: Config
          description: Network configuration from model.json.
        hashes:
          additionalProperties:
            type: string
          type: object
          title: Hashes
          description: sha256 of each loaded model file.
        batching:
          $ref: '#/components/schemas/BatchingInfo'
      type: object
      required:
      - name
      - version
      - precision
      - feature_channels
      - latent_dim
      - points_per_strand
      - max_strands
      - formats
      - config
      - hashes
      - batching
      title: ModelDescription
      description: '`GET /v1/model`.'
    Readiness:
      properties:
        status:
          type: string
          enum:
          - ready
          - loading
          - draining
          title: Status
        model_version:
          anyOf:
          - type: string
          - type: 'null'
          title: Model Version
      type: object
      required:
      - status
      title: Readiness
    ReconstructResponse:
      properties:
        model_version:
          type: string
          title: Model Version
        strand_count:
          type: integer
          title: Strand Count
        points_per_strand:
          type: integer
          title: Points Per Strand
        point_count:
          type: integer
          title: Point Count
          description: strand_count × points_per_strand.
        grid:
          $ref: '#/components/schemas/Grid'
        timings:
          additionalProperties:
            type: number
          type: object
          title: Timings
          description: Milliseconds per stage, and `total`.
        latent:
          items:
            type: number
          type: array
          title: Latent
          description: The hairstyle's code z, for /interpolate.
        mirror_latent:
          anyOf:
          - items:
              type: number
            type: array
          - type: 'null'
          title: Mirror Latent
          description: 'The mirror image''s code, when the strands were mirror-averaged (in a binary answer
            the `X-Mirror-Latent` header): with `latent`, for /interpolate''s `mirror_latents`.'
        strands:
          items:
            items:
              items:
                type: number
              type: array
            type: array
          type: array
          title: Strands
          description: Strands, root first, [x, y, z] in metres, SPEC frame (y up, face +z).
        fit:
          type: boolean
          title: Fit
          description: Whether the strands were fitted to the input.
        view:
          anyOf:
          - $ref: '#/components/schemas/ViewUsed'
          - type: 'null'
          description: The view used (also the `X-View` header); null without fit/debug.
        debug:
          anyOf:
          - $ref: '#/components/schemas/DebugImages'
          - type: 'null'
      type: object
      required:
      - model_version
      - strand_count
      - points_per_strand
      - point_count
      - grid
      - timings
      - latent
      - strands
      - fit
      title: ReconstructResponse
      description: '`POST /reconstruct` with `format=json`.'
    ViewUsed:
      properties:
        rx:
          type: number
          title: Rx
          description: Degrees.
        ry:
          type: number
          title: Ry
          description: Degrees.
        rz:
          type: number
          title: Rz
          description: Degrees.
        tx:
          type: number
          title: Tx
          description: Metres.
        ty:
          type: number
          title: Ty
          description: Metres.
        tz:
          type: number
          title: Tz
          description: Metres.
        source:
          type: string
          enum:
          - pose
          - form
          - network
          - label
          title: Source
          description: '`pose`: the photo''s head pose; `form`: the `view` field; `network`: read by the
            model''s view head from the orientation image''s code and label; `label`: searched for from
            the label channel alone (a model without a view head).'
      type: object
      required:
      - rx
      - ry
      - rz
      - tx
      - ty
      - tz
      - source
      title: ViewUsed
      description: The SPEC §4 view the answer was fitted (and drawn) in.
    InterpolateRequest:
      additionalProperties: false
      description: |-
        `POST /interpolate` (JSON body; the same fields as form fields with `images`).

        Hairstyles are `latents` (codes from earlier answers) or uploaded `images`. The blend
        is one of: `weights` (one per hairstyle, normalised to sum 1), `corners` = [s, t] for
        the four-corner bilinear blend of four hairstyles ordered (0,0), (1,0), (0,1), (1,1)
        (paper Fig. 12), or `steps` for a sequence (two hairstyles: `steps` blends from the
        first to the second; four: a steps × steps grid, row-major, t then s). None of them:
        equal weights.
      properties:
        latents:
          anyOf:
          - items:
              items:
                type: number
              type: array
            type: array
          - type: 'null'
          default: null
          description: Latent codes z (each `latent_dim` values in [-1, 1]).
          title: Latents
        mirror_latents:
          anyOf:
          - items:
              items:
                type: number
              type: array
            type: array
          - type: 'null'
          default: null
          description: 'With `latents`: each one''s `mirror_latent` from its answer. Then every frame
            is mirror-averaged as /reconstruct''s answers are, so a weight of 1 gives back that answer;
            without them frames decode `latents` alone.'
          title: Mirror Latents
        weights:
          anyOf:
          - items:
              type: number
            type: array
          - type: 'null'
          default: null
          description: One weight ≥ 0 per hairstyle.
          title: Weights
        corners:
          anyOf:
          - maxItems: 2
            minItems: 2
            prefixItems:
            - type: number
            - type: number
            type: array
          - type: 'null'
          default: null
          description: '[s, t] in [0, 1]² for four hairstyles.'
          title: Corners
        steps:
          anyOf:
          - type: integer
          - type: 'null'
          default: null
          description: Frames of a sequence (2 … max_steps).
          title: Steps
        strands:
          default: 1024
          description: Strands per hairstyle.
          title: Strands
          type: integer
        format:
          default: json
          enum:
          - json
          - npz
          - glb
          - data
          - hair
          - usd
          title: Format
          type: string
        refine:
          default: true
          title: Refine
          type: boolean
        fit:
          default: true
          description: 'With images: frames that are one image''s own hairstyle (its weight 1) are fitted
            to that image in its view; blends and latents are not fitted.'
          title: Fit
          type: boolean
        bust:
          default: false
          description: Add the bust mesh (glb, usd).
          title: Bust
          type: boolean
        mirror:
          anyOf:
          - type: boolean
          - type: 'null'
          default: null
          description: 'With images: mirror-average their answers as /reconstruct''s `mirror` does. Default:
            the service''s `HAIRNET_MIRROR_AVERAGE` (on). With latents, `mirror_latents` decide it.'
          title: Mirror
      title: InterpolateRequest
      type: object
