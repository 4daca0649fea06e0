//! The Kubernetes manifests (deploy/k8s, a kustomization): rendered offline with
//! `kubectl kustomize` and checked against the Kubernetes 1.32 schemas with `kubernetes-validate`
//! (PyPI, in target/py-venv) in strict mode; every flag the containers are started with is one the
//! binary they run accepts. Not applied to a cluster (none in CI).

use std::process::Command;

use thermoloco_tests::{binary, python, workspace};

const CONTAINERS: &str = r#"
import json, sys, yaml
containers = []
for document in yaml.safe_load_all(open(sys.argv[1])):
    spec = (document or {}).get("spec", {}).get("template", {}).get("spec", {})
    for container in spec.get("containers", []):
        containers.append({"kind": document["kind"], "name": document["metadata"]["name"],
                           "image": container["image"], "args": container.get("args", [])})
print(json.dumps(containers))
"#;

#[test]
fn the_kustomization_renders_validates_and_starts_each_binary_with_flags_it_has() {
    let folder = std::env::temp_dir().join(format!("thermoloco-k8s-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&folder);
    std::fs::create_dir_all(&folder).unwrap();
    for entry in std::fs::read_dir(workspace().join("deploy/k8s")).unwrap() {
        let path = entry.unwrap().path();
        std::fs::copy(&path, folder.join(path.file_name().unwrap())).unwrap();
    }
    std::fs::write(folder.join("token.txt"), "a-shared-secret\n").unwrap();
    let rendered = Command::new("kubectl").arg("kustomize").arg(&folder).output().expect("kubectl is installed");
    assert!(rendered.status.success(), "{}", String::from_utf8_lossy(&rendered.stderr));
    let manifest = folder.join("rendered.yaml");
    std::fs::write(&manifest, &rendered.stdout).unwrap();
    let validator = python().with_file_name("kubernetes-validate");
    let validated = Command::new(validator).args(["--strict", "-k", "1.32.0"]).arg(&manifest).output().unwrap();
    let report = String::from_utf8_lossy(&validated.stdout).to_string() + &String::from_utf8_lossy(&validated.stderr);
    assert!(validated.status.success(), "{report}");
    for resource in ["namespace/thermoloco", "statefulset/learner", "deployment/actor", "deployment/evaluator"] {
        assert!(report.contains(&format!("resource {resource} against")), "{resource} not checked: {report}");
    }
    for resource in
        ["service/learner", "service/evaluator", "secret/thermoloco-token-", "configmap/thermoloco-train-config-"]
    {
        assert!(report.contains(resource), "{resource} not checked: {report}");
    }
    let listed = Command::new(python()).args(["-c", CONTAINERS]).arg(&manifest).output().unwrap();
    assert!(listed.status.success(), "{}", String::from_utf8_lossy(&listed.stderr));
    let containers: Vec<serde_json::Value> = serde_json::from_slice(&listed.stdout).unwrap();
    assert_eq!(containers.len(), 3, "{containers:?}");
    for container in &containers {
        let image = container["image"].as_str().unwrap();
        let args: Vec<&str> = container["args"].as_array().unwrap().iter().map(|arg| arg.as_str().unwrap()).collect();
        let mut help = match image.split(':').next().unwrap() {
            "thermoloco-learner" => Command::new(binary("thermoloco")),
            "thermoloco-actor" => Command::new(binary("thermoloco-actor")),
            "thermoloco-evaluator" => Command::new(binary("thermoloco-evaluator")),
            other => panic!("unknown image {other}"),
        };
        // The learner image's entry point is `thermoloco`; its first argument is the command.
        if image.starts_with("thermoloco-learner") {
            help.arg(args[0]);
        }
        let help = help.arg("--help").output().unwrap();
        let text = String::from_utf8_lossy(&help.stdout);
        for flag in args.iter().filter(|arg| arg.starts_with("--")) {
            assert!(text.contains(&format!("{flag} ")), "{image}: `{flag}` is not a flag of its binary:\n{text}");
        }
    }
    let _ = std::fs::remove_dir_all(&folder);
}
