//! The per-tick algorithms allocate nothing once `Data` exists (the
//! runtime calls them every millisecond).

mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use exo_model::spatial::{Force, Vec3};
use exo_model::*;

struct Counting;
static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::SeqCst);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn algorithms_allocate_nothing_after_setup() {
    let model = common::biped();
    let n = model.nv();
    let mut data = Data::new(&model);
    let mut derivatives = RneaDerivatives::new(&model, 2);
    let mut analytical = AnalyticalRneaDerivatives::new(&model);
    let mut aba = Aba::new(&model);
    let mut kinematics_hessian = KinematicsHessian::new(&model);
    let mut velocity_hessian = RneaVelocityHessian::new(&model);
    let mut projected = ProjectedRneaDerivatives::new(&model);
    let mut h = vec![0.0; 4 * n * n];
    let mut g = vec![0.0; 2 * n];
    let mut vv = vec![0.0; n * n];
    let weights = FrameWeights { position: Vec3([1.0, 0.5, 0.2]), ..FrameWeights::zeros() };
    let q = vec![0.1; n];
    let v = vec![0.2; n];
    let a = vec![0.3; n];
    let sole = model.frame_id("left_sole").unwrap();
    let fext = [ExternalWrench { frame: sole, wrench: Force { lin: Vec3([1.0, 2.0, 300.0]), ang: Vec3([0.0; 3]) } }];
    let before = ALLOCATIONS.load(Ordering::SeqCst);
    for _ in 0..3 {
        rnea(&model, &mut data, &q, &v, &a, &fext);
        crba(&model, &mut data, &q);
        nonlinear_effects(&model, &mut data, &q, &v);
        gravity(&model, &mut data, &q);
        forward_dynamics(&model, &mut data, &q, &v, &a, &fext).unwrap();
        forward_kinematics_acceleration(&model, &mut data, &q, &v, &a);
        frame_jacobian(&model, &mut data, sole, ReferenceFrame::LocalWorldAligned);
        frame_jacobian_drift(&model, &data, sole, ReferenceFrame::LocalWorldAligned);
        com_jacobian(&model, &mut data);
        center_of_mass_velocity(&model, &mut data);
        centroidal_momentum(&model, &mut data);
        derivatives.compute(&model, &q, &v, &a, &fext);
        analytical.compute(&model, &q, &v, &a, &fext);
        aba.compute(&model, &q, &v, &a, &fext).unwrap();
        forward_kinematics(&model, &mut data, &q);
        kinematics_hessian.add_frame(&model, &data, &v, sole, &weights, &mut h);
        kinematics_hessian.add_frame_gradient(&model, &data, &v, sole, &weights, &mut g);
        kinematics_hessian.add_com(&model, &data, &Vec3([0.0, 0.0, 1.0]), &mut h);
        velocity_hessian.add(&model, &data, &v, &mut vv);
        projected.compute(&model, &q, &v, &a, &fext, &v);
    }
    let after = ALLOCATIONS.load(Ordering::SeqCst);
    assert_eq!(after - before, 0, "{} allocations in the loop", after - before);
}
