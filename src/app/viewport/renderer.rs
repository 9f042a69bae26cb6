//! The viewport renderer: draws points, block meshes and lines with wgpu into an offscreen
//! colour + depth target, then blits that image into egui's render pass.
//!
//! It knows nothing of the session: it gets a [`Frame`] (camera matrices, draw options and
//! `Arc`s of vertex data tagged with generation numbers) through an egui_wgpu paint
//! callback, uploads data whose generation changed, and draws. Rendering offscreen keeps
//! the 3D depth test independent of how egui's own pass is set up (no depth buffer, one
//! sample, in both eframe and the headless renderer).

use bytemuck::{Pod, Zeroable};
use egui_wgpu::wgpu;
use egui_wgpu::{CallbackResources, CallbackTrait, ScreenDescriptor};
use glam::{Mat4, Vec3};

use std::sync::Arc;

const COLOR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;
const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;
/// Background of the 3D view (display values).
pub const BACKGROUND: [f64; 3] = [0.11, 0.12, 0.14];

/// A mesh vertex: position (scene frame), normal, RGBA.
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct MeshVertex {
    /// Position, scene frame.
    pub pos: [f32; 3],
    /// Face normal.
    pub normal: [f32; 3],
    /// RGBA, 8 bits each (display values).
    pub color: [u8; 4],
}

/// A line vertex (pairs make segments).
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct LineVertex {
    /// Position, scene frame.
    pub pos: [f32; 3],
    /// RGBA.
    pub color: [u8; 4],
}

/// Vertex data with a generation number: the renderer re-uploads when the number changes.
#[derive(Clone, Debug)]
pub struct Tagged<T> {
    /// Changes whenever `data` does.
    pub generation: u64,
    /// The data.
    pub data: Arc<Vec<T>>,
}

impl<T> Default for Tagged<T> {
    fn default() -> Self {
        Tagged { generation: 0, data: Arc::new(Vec::new()) }
    }
}

#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
struct Uniforms {
    clip_from_world: [[f32; 4]; 4],
    eye: [f32; 4],
    viewport: [f32; 4],
    params: [f32; 4],
}

/// Everything one frame of the viewport needs.
#[derive(Clone, Debug)]
pub struct Frame {
    /// Size of the viewport in physical pixels.
    pub size_px: [u32; 2],
    /// `clip_from_world` of the camera.
    pub clip_from_world: Mat4,
    /// Eye position, scene frame.
    pub eye: Vec3,
    /// Focal length in pixels (for splats sized in metres).
    pub focal_px: f32,
    /// Smallest splat diameter in pixels.
    pub point_px: f32,
    /// Splat diameter in metres (0: fixed pixel size).
    pub point_m: f32,
    /// Point positions (scene frame), in draw order: any prefix is an even thinning.
    pub points: Tagged<[f32; 3]>,
    /// Point colours, same order.
    pub point_colors: Tagged<[u8; 4]>,
    /// How many points to draw (the point budget).
    pub draw_points: u32,
    /// Draw one-pixel points instead of splats (cheap; while the camera moves).
    pub fast_points: bool,
    /// Block mesh triangles.
    pub mesh: Tagged<MeshVertex>,
    /// Mesh opacity: 1 opaque, less for see-through blocks.
    pub mesh_alpha: f32,
    /// Line segments (wireframe, selection outline).
    pub lines: Tagged<LineVertex>,
}

struct Uploaded {
    generation: u64,
    buffer: Option<wgpu::Buffer>,
    len: u32,
}

impl Uploaded {
    fn new() -> Self {
        Uploaded { generation: u64::MAX, buffer: None, len: 0 }
    }

    fn sync<T: Pod>(&mut self, device: &wgpu::Device, queue: &wgpu::Queue, tagged: &Tagged<T>, label: &str) {
        if self.generation == tagged.generation {
            return;
        }
        self.generation = tagged.generation;
        let bytes: &[u8] = bytemuck::cast_slice(tagged.data.as_slice());
        self.len = tagged.data.len() as u32;
        if bytes.is_empty() {
            return;
        }
        let fits = self.buffer.as_ref().is_some_and(|b| b.size() >= bytes.len() as u64);
        if !fits {
            self.buffer = Some(device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: bytes.len() as u64,
                usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            }));
        }
        if let Some(b) = &self.buffer {
            queue.write_buffer(b, 0, bytes);
        }
    }
}

struct Targets {
    size: [u32; 2],
    color: wgpu::TextureView,
    depth: wgpu::TextureView,
    blit_group: wgpu::BindGroup,
}

/// The GPU side of the viewport, kept in egui_wgpu's callback resources.
pub struct ViewportRenderer {
    points_pipeline: wgpu::RenderPipeline,
    fast_points_pipeline: wgpu::RenderPipeline,
    mesh_pipeline: wgpu::RenderPipeline,
    mesh_blend_pipeline: wgpu::RenderPipeline,
    lines_pipeline: wgpu::RenderPipeline,
    blit_pipeline: wgpu::RenderPipeline,
    blit_layout: wgpu::BindGroupLayout,
    sampler: wgpu::Sampler,
    uniforms: wgpu::Buffer,
    uniform_group: wgpu::BindGroup,
    points: Uploaded,
    colors: Uploaded,
    mesh: Uploaded,
    lines: Uploaded,
    targets: Option<Targets>,
}

/// Puts the viewport renderer into a render state's callback resources. Call once, before
/// the first frame; `target_format` is the format of egui's target (one sample, no depth).
pub fn install(render_state: &egui_wgpu::RenderState) {
    let r = ViewportRenderer::new(&render_state.device, render_state.target_format);
    render_state.renderer.write().callback_resources.insert(r);
}

fn vertex_attrs(formats: &[(u32, wgpu::VertexFormat, u64)]) -> Vec<wgpu::VertexAttribute> {
    formats
        .iter()
        .map(|&(location, format, offset)| wgpu::VertexAttribute { format, offset, shader_location: location })
        .collect()
}

impl ViewportRenderer {
    fn new(device: &wgpu::Device, target_format: wgpu::TextureFormat) -> Self {
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("viewport shaders"),
            source: wgpu::ShaderSource::Wgsl(include_str!("shader.wgsl").into()),
        });
        let uniform_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("viewport uniforms"),
            entries: &[wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Uniform,
                    has_dynamic_offset: false,
                    min_binding_size: None,
                },
                count: None,
            }],
        });
        let uniforms = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("viewport uniforms"),
            size: std::mem::size_of::<Uniforms>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let uniform_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("viewport uniforms"),
            layout: &uniform_layout,
            entries: &[wgpu::BindGroupEntry { binding: 0, resource: uniforms.as_entire_binding() }],
        });
        let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("viewport 3d"),
            bind_group_layouts: &[Some(&uniform_layout)],
            immediate_size: 0,
        });

        let depth = |write: bool| wgpu::DepthStencilState {
            format: DEPTH_FORMAT,
            depth_write_enabled: Some(write),
            depth_compare: Some(wgpu::CompareFunction::LessEqual),
            stencil: wgpu::StencilState::default(),
            bias: wgpu::DepthBiasState::default(),
        };
        let pipeline = |label: &str,
                        vs: &str,
                        fs: &str,
                        buffers: &[Option<wgpu::VertexBufferLayout<'_>>],
                        topology: wgpu::PrimitiveTopology,
                        blend: Option<wgpu::BlendState>,
                        depth_write: bool| {
            device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some(label),
                layout: Some(&layout),
                vertex: wgpu::VertexState {
                    module: &module,
                    entry_point: Some(vs),
                    compilation_options: Default::default(),
                    buffers,
                },
                primitive: wgpu::PrimitiveState { topology, cull_mode: None, ..Default::default() },
                depth_stencil: Some(depth(depth_write)),
                multisample: wgpu::MultisampleState::default(),
                fragment: Some(wgpu::FragmentState {
                    module: &module,
                    entry_point: Some(fs),
                    compilation_options: Default::default(),
                    targets: &[Some(wgpu::ColorTargetState {
                        format: COLOR_FORMAT,
                        blend,
                        write_mask: wgpu::ColorWrites::ALL,
                    })],
                }),
                multiview_mask: None,
                cache: None,
            })
        };

        let pos_attr = vertex_attrs(&[(0, wgpu::VertexFormat::Float32x3, 0)]);
        let col_attr = vertex_attrs(&[(1, wgpu::VertexFormat::Unorm8x4, 0)]);
        let point_buffers = [
            Some(wgpu::VertexBufferLayout {
                array_stride: 12,
                step_mode: wgpu::VertexStepMode::Instance,
                attributes: &pos_attr,
            }),
            Some(wgpu::VertexBufferLayout {
                array_stride: 4,
                step_mode: wgpu::VertexStepMode::Instance,
                attributes: &col_attr,
            }),
        ];
        let fast_point_buffers = [
            Some(wgpu::VertexBufferLayout { array_stride: 12, step_mode: wgpu::VertexStepMode::Vertex, attributes: &pos_attr }),
            Some(wgpu::VertexBufferLayout { array_stride: 4, step_mode: wgpu::VertexStepMode::Vertex, attributes: &col_attr }),
        ];
        let mesh_attr = vertex_attrs(&[
            (0, wgpu::VertexFormat::Float32x3, 0),
            (1, wgpu::VertexFormat::Float32x3, 12),
            (2, wgpu::VertexFormat::Unorm8x4, 24),
        ]);
        let mesh_buffers = [Some(wgpu::VertexBufferLayout {
            array_stride: std::mem::size_of::<MeshVertex>() as u64,
            step_mode: wgpu::VertexStepMode::Vertex,
            attributes: &mesh_attr,
        })];
        let line_attr =
            vertex_attrs(&[(0, wgpu::VertexFormat::Float32x3, 0), (1, wgpu::VertexFormat::Unorm8x4, 12)]);
        let line_buffers = [Some(wgpu::VertexBufferLayout {
            array_stride: std::mem::size_of::<LineVertex>() as u64,
            step_mode: wgpu::VertexStepMode::Vertex,
            attributes: &line_attr,
        })];
        let tri = wgpu::PrimitiveTopology::TriangleList;
        let points_pipeline = pipeline("points", "vs_point", "fs_point", &point_buffers, tri, None, true);
        let fast_points_pipeline = pipeline(
            "points (1 px)",
            "vs_point_fast",
            "fs_point_fast",
            &fast_point_buffers,
            wgpu::PrimitiveTopology::PointList,
            None,
            true,
        );
        let mesh_pipeline = pipeline("mesh", "vs_mesh", "fs_mesh", &mesh_buffers, tri, None, true);
        let mesh_blend_pipeline = pipeline(
            "mesh see-through",
            "vs_mesh",
            "fs_mesh",
            &mesh_buffers,
            tri,
            Some(wgpu::BlendState::ALPHA_BLENDING),
            false,
        );
        let lines_pipeline = pipeline(
            "lines",
            "vs_line",
            "fs_line",
            &line_buffers,
            wgpu::PrimitiveTopology::LineList,
            Some(wgpu::BlendState::ALPHA_BLENDING),
            true,
        );

        let blit_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("viewport blit"),
            entries: &[
                wgpu::BindGroupLayoutEntry {
                    binding: 0,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Texture {
                        sample_type: wgpu::TextureSampleType::Float { filterable: true },
                        view_dimension: wgpu::TextureViewDimension::D2,
                        multisampled: false,
                    },
                    count: None,
                },
                wgpu::BindGroupLayoutEntry {
                    binding: 1,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering),
                    count: None,
                },
            ],
        });
        let blit_pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("viewport blit"),
            bind_group_layouts: &[Some(&blit_layout)],
            immediate_size: 0,
        });
        let blit_pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("viewport blit"),
            layout: Some(&blit_pipeline_layout),
            vertex: wgpu::VertexState {
                module: &module,
                entry_point: Some("vs_blit"),
                compilation_options: Default::default(),
                buffers: &[],
            },
            primitive: wgpu::PrimitiveState::default(),
            depth_stencil: None,
            multisample: wgpu::MultisampleState::default(),
            fragment: Some(wgpu::FragmentState {
                module: &module,
                entry_point: Some(if target_format.is_srgb() { "fs_blit_srgb" } else { "fs_blit" }),
                compilation_options: Default::default(),
                targets: &[Some(wgpu::ColorTargetState {
                    format: target_format,
                    blend: None,
                    write_mask: wgpu::ColorWrites::ALL,
                })],
            }),
            multiview_mask: None,
            cache: None,
        });
        let sampler = device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("viewport blit"),
            mag_filter: wgpu::FilterMode::Nearest,
            min_filter: wgpu::FilterMode::Nearest,
            ..Default::default()
        });
        ViewportRenderer {
            points_pipeline,
            fast_points_pipeline,
            mesh_pipeline,
            mesh_blend_pipeline,
            lines_pipeline,
            blit_pipeline,
            blit_layout,
            sampler,
            uniforms,
            uniform_group,
            points: Uploaded::new(),
            colors: Uploaded::new(),
            mesh: Uploaded::new(),
            lines: Uploaded::new(),
            targets: None,
        }
    }

    fn ensure_targets(&mut self, device: &wgpu::Device, size: [u32; 2]) {
        if self.targets.as_ref().is_some_and(|t| t.size == size) {
            return;
        }
        let texture = |format, usage, label| {
            device
                .create_texture(&wgpu::TextureDescriptor {
                    label: Some(label),
                    size: wgpu::Extent3d { width: size[0], height: size[1], depth_or_array_layers: 1 },
                    mip_level_count: 1,
                    sample_count: 1,
                    dimension: wgpu::TextureDimension::D2,
                    format,
                    usage,
                    view_formats: &[],
                })
                .create_view(&wgpu::TextureViewDescriptor::default())
        };
        let color = texture(
            COLOR_FORMAT,
            wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::TEXTURE_BINDING,
            "viewport colour",
        );
        let depth = texture(DEPTH_FORMAT, wgpu::TextureUsages::RENDER_ATTACHMENT, "viewport depth");
        let blit_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("viewport blit"),
            layout: &self.blit_layout,
            entries: &[
                wgpu::BindGroupEntry { binding: 0, resource: wgpu::BindingResource::TextureView(&color) },
                wgpu::BindGroupEntry { binding: 1, resource: wgpu::BindingResource::Sampler(&self.sampler) },
            ],
        });
        self.targets = Some(Targets { size, color, depth, blit_group });
    }

    fn draw(&mut self, device: &wgpu::Device, queue: &wgpu::Queue, f: &Frame) -> Option<wgpu::CommandBuffer> {
        let [w, h] = f.size_px;
        let max = device.limits().max_texture_dimension_2d;
        if w == 0 || h == 0 || w > max || h > max {
            return None;
        }
        self.points.sync(device, queue, &f.points, "points");
        self.colors.sync(device, queue, &f.point_colors, "point colours");
        self.mesh.sync(device, queue, &f.mesh, "block meshes");
        self.lines.sync(device, queue, &f.lines, "lines");
        self.ensure_targets(device, [w, h]);
        let u = Uniforms {
            clip_from_world: f.clip_from_world.to_cols_array_2d(),
            eye: f.eye.extend(1.0).to_array(),
            viewport: [w as f32, h as f32, f.point_px, f.point_m],
            params: [f.focal_px, f.mesh_alpha.clamp(0.0, 1.0), 0.0, 0.0],
        };
        queue.write_buffer(&self.uniforms, 0, bytemuck::bytes_of(&u));
        let targets = self.targets.as_ref()?;
        let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("viewport") });
        {
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("viewport 3d"),
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view: &targets.color,
                    resolve_target: None,
                    ops: wgpu::Operations {
                        load: wgpu::LoadOp::Clear(wgpu::Color {
                            r: BACKGROUND[0],
                            g: BACKGROUND[1],
                            b: BACKGROUND[2],
                            a: 1.0,
                        }),
                        store: wgpu::StoreOp::Store,
                    },
                    depth_slice: None,
                })],
                depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                    view: &targets.depth,
                    depth_ops: Some(wgpu::Operations { load: wgpu::LoadOp::Clear(1.0), store: wgpu::StoreOp::Store }),
                    stencil_ops: None,
                }),
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            pass.set_bind_group(0, &self.uniform_group, &[]);
            let n = f.draw_points.min(self.points.len).min(self.colors.len);
            if let (Some(p), Some(c), true) = (&self.points.buffer, &self.colors.buffer, n > 0) {
                pass.set_vertex_buffer(0, p.slice(..));
                pass.set_vertex_buffer(1, c.slice(..));
                if f.fast_points {
                    pass.set_pipeline(&self.fast_points_pipeline);
                    pass.draw(0..n, 0..1);
                } else {
                    pass.set_pipeline(&self.points_pipeline);
                    pass.draw(0..6, 0..n);
                }
            }
            if let (Some(m), true) = (&self.mesh.buffer, self.mesh.len > 0 && f.mesh_alpha > 0.0) {
                pass.set_pipeline(if f.mesh_alpha < 1.0 { &self.mesh_blend_pipeline } else { &self.mesh_pipeline });
                pass.set_vertex_buffer(0, m.slice(..));
                pass.draw(0..self.mesh.len, 0..1);
            }
            if let (Some(l), true) = (&self.lines.buffer, self.lines.len > 1) {
                pass.set_pipeline(&self.lines_pipeline);
                pass.set_vertex_buffer(0, l.slice(..));
                pass.draw(0..(self.lines.len & !1), 0..1);
            }
        }
        Some(encoder.finish())
    }
}

/// The paint callback: one per frame, carrying the [`Frame`].
pub struct ViewportCallback(pub Frame);

impl CallbackTrait for ViewportCallback {
    fn prepare(
        &self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        _screen: &ScreenDescriptor,
        _encoder: &mut wgpu::CommandEncoder,
        resources: &mut CallbackResources,
    ) -> Vec<wgpu::CommandBuffer> {
        let Some(r) = resources.get_mut::<ViewportRenderer>() else { return Vec::new() };
        r.draw(device, queue, &self.0).into_iter().collect()
    }

    fn paint(
        &self,
        _info: egui::PaintCallbackInfo,
        pass: &mut wgpu::RenderPass<'static>,
        resources: &CallbackResources,
    ) {
        let Some(r) = resources.get::<ViewportRenderer>() else { return };
        let Some(t) = &r.targets else { return };
        if t.size != self.0.size_px {
            return;
        }
        pass.set_pipeline(&r.blit_pipeline);
        pass.set_bind_group(0, &t.blit_group, &[]);
        pass.draw(0..3, 0..1);
    }
}

/// Whether [`install`] was called on this render state.
pub fn installed(render_state: &egui_wgpu::RenderState) -> bool {
    render_state.renderer.read().callback_resources.get::<ViewportRenderer>().is_some()
}
