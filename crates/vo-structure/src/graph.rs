//! Which file imports which: every path of a [`Tree`] resolved to the module that defines what
//! it names (through re-exports and globs), and the circles of the resulting file graph.

use std::collections::{BTreeMap, BTreeSet};
use std::path::PathBuf;

use crate::tree::{Binding, ModId, PathRef, Tree};

/// Re-exports followed before a path counts as unresolved.
const MAX_DEPTH: usize = 64;

/// Where a path leads.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Resolved {
    /// Into a module of the crate: the module itself (`is_module`) or an item it defines.
    Local { module: ModId, is_module: bool },
    /// Out of the crate (another crate, the prelude).
    External,
    /// Not found among the names syn sees (an item a macro defines, or a name looked up again
    /// while it is being looked up: a glob circle).
    Unknown,
}

/// One file importing from another: (from, to, line, path).
pub(crate) type FileImport = (PathBuf, PathBuf, usize, String);

/// The imports between the files of the tree, sorted.
pub(crate) fn file_imports(tree: &Tree) -> Vec<FileImport> {
    let mut out = BTreeSet::new();
    for (id, module) in tree.modules.iter().enumerate() {
        for r in &module.refs {
            if let Some(target) = resolve_ref(tree, id, r) {
                let to = &tree.modules[target].file;
                if *to != module.file {
                    out.insert((module.file.clone(), to.clone(), r.line, r.text()));
                }
            }
        }
    }
    out.into_iter().collect()
}

/// The module a reference leads into, when it leads into the crate.
fn resolve_ref(tree: &Tree, from: ModId, r: &PathRef) -> Option<ModId> {
    let module = &tree.modules[from];
    let first = r.segments.first()?.as_str();
    if !r.is_use {
        // `self` the receiver, `crate` in `pub(crate)`: no path.
        if r.segments.len() == 1 && matches!(first, "crate" | "self" | "super" | "Self") {
            return None;
        }
        let qualified =
            matches!(first, "crate" | "self" | "super") || module.children.contains_key(first);
        let named = module.defs.contains(first)
            || module
                .uses
                .iter()
                .any(|u| u.binding == Binding::Name(first.to_string()));
        let through_glob = !named && module.uses.iter().any(|u| u.is_glob());
        if !qualified && !through_glob {
            return None;
        }
    }
    let mut resolver = Resolver {
        tree,
        looking_up: Vec::new(),
    };
    match resolver.path(from, &r.segments, true) {
        // A single name in code is a value or a type, never a module: a module found is a
        // local variable that shares its name.
        Resolved::Local {
            is_module: true, ..
        } if !r.is_use && r.segments.len() == 1 => None,
        Resolved::Local { module, .. } => Some(module),
        Resolved::External | Resolved::Unknown => None,
    }
}

/// Name resolution with the names being looked up, so that circles of globs and re-exports
/// end.
struct Resolver<'a> {
    tree: &'a Tree,
    looking_up: Vec<(ModId, String)>,
}

impl Resolver<'_> {
    /// Resolves `segments` as written in module `from`. `top`: the path as written in code,
    /// where a last name syn cannot see is taken to be in the module named before it; in the
    /// re-exports followed on the way it is not found.
    fn path(&mut self, from: ModId, segments: &[String], top: bool) -> Resolved {
        if self.looking_up.len() > MAX_DEPTH || segments.is_empty() {
            return Resolved::Unknown;
        }
        let tree = self.tree;
        let (mut current, rest) = match segments[0].as_str() {
            "crate" => (0, &segments[1..]),
            "self" => (from, &segments[1..]),
            "super" => match tree.modules[from].parent {
                Some(p) => (p, &segments[1..]),
                None => return Resolved::Unknown,
            },
            name => match self.lookup(from, name) {
                Resolved::Local {
                    module,
                    is_module: true,
                } => (module, &segments[1..]),
                // `Type::method`, `Enum::Variant`: the item's module.
                item @ Resolved::Local { .. } => return item,
                // Not a name of the module: another crate or the prelude.
                Resolved::External | Resolved::Unknown => return Resolved::External,
            },
        };
        for segment in rest {
            if segment == "super" {
                match tree.modules[current].parent {
                    Some(p) => current = p,
                    None => return Resolved::Unknown,
                }
                continue;
            }
            if segment == "self" {
                continue;
            }
            match self.lookup(current, segment) {
                Resolved::Local {
                    module,
                    is_module: true,
                } => current = module,
                item @ Resolved::Local { .. } => return item,
                Resolved::External => return Resolved::External,
                Resolved::Unknown if top => {
                    return Resolved::Local {
                        module: current,
                        is_module: false,
                    }
                }
                Resolved::Unknown => return Resolved::Unknown,
            }
        }
        Resolved::Local {
            module: current,
            is_module: true,
        }
    }

    /// What `name` means in module `m`: a child module, an item it defines, or what a `use`
    /// of it binds to that name (by name, or through a glob).
    fn lookup(&mut self, m: ModId, name: &str) -> Resolved {
        let key = (m, name.to_string());
        if self.looking_up.contains(&key) || self.looking_up.len() > MAX_DEPTH {
            return Resolved::Unknown;
        }
        let module = &self.tree.modules[m];
        if let Some(&child) = module.children.get(name) {
            return Resolved::Local {
                module: child,
                is_module: true,
            };
        }
        if module.defs.contains(name) {
            return Resolved::Local {
                module: m,
                is_module: false,
            };
        }
        self.looking_up.push(key);
        let found = self.through_uses(m, name);
        self.looking_up.pop();
        found
    }

    fn through_uses(&mut self, m: ModId, name: &str) -> Resolved {
        let module = &self.tree.modules[m];
        let binding = Binding::Name(name.to_string());
        if let Some(u) = module.uses.iter().find(|u| u.binding == binding) {
            return self.path(m, &u.segments, false);
        }
        for u in module.uses.iter().filter(|u| u.is_glob()) {
            if let Resolved::Local {
                module: source,
                is_module: true,
            } = self.path(m, &u.segments, false)
            {
                match self.lookup(source, name) {
                    found @ (Resolved::Local { .. } | Resolved::External) => return found,
                    Resolved::Unknown => {}
                }
            }
        }
        Resolved::Unknown
    }
}

/// The strongly connected components of more than one node of a directed graph, each sorted,
/// in the order of their smallest node (Tarjan's algorithm).
pub(crate) fn circles<N: Ord + Clone>(nodes: &[N], edges: &[(N, N)]) -> Vec<Vec<N>> {
    let index_of: BTreeMap<&N, usize> = nodes.iter().enumerate().map(|(i, n)| (n, i)).collect();
    let mut adjacent = vec![Vec::new(); nodes.len()];
    for (a, b) in edges {
        if let (Some(&i), Some(&j)) = (index_of.get(a), index_of.get(b)) {
            adjacent[i].push(j);
        }
    }
    let mut state = Tarjan {
        adjacent: &adjacent,
        index: vec![None; nodes.len()],
        low: vec![0; nodes.len()],
        on_stack: vec![false; nodes.len()],
        stack: Vec::new(),
        next: 0,
        components: Vec::new(),
    };
    for v in 0..nodes.len() {
        if state.index[v].is_none() {
            state.connect(v);
        }
    }
    let mut out: Vec<Vec<N>> = state
        .components
        .into_iter()
        .filter(|c| c.len() > 1)
        .map(|c| {
            let mut c: Vec<N> = c.into_iter().map(|i| nodes[i].clone()).collect();
            c.sort();
            c
        })
        .collect();
    out.sort();
    out
}

struct Tarjan<'a> {
    adjacent: &'a [Vec<usize>],
    index: Vec<Option<usize>>,
    low: Vec<usize>,
    on_stack: Vec<bool>,
    stack: Vec<usize>,
    next: usize,
    components: Vec<Vec<usize>>,
}

impl Tarjan<'_> {
    fn connect(&mut self, v: usize) {
        self.index[v] = Some(self.next);
        self.low[v] = self.next;
        self.next += 1;
        self.stack.push(v);
        self.on_stack[v] = true;
        for &w in &self.adjacent[v] {
            match self.index[w] {
                None => {
                    self.connect(w);
                    self.low[v] = self.low[v].min(self.low[w]);
                }
                Some(iw) if self.on_stack[w] => self.low[v] = self.low[v].min(iw),
                Some(_) => {}
            }
        }
        if Some(self.low[v]) == self.index[v] {
            let mut component = Vec::new();
            while let Some(w) = self.stack.pop() {
                self.on_stack[w] = false;
                component.push(w);
                if w == v {
                    break;
                }
            }
            self.components.push(component);
        }
    }
}
